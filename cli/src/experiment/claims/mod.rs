//! `maple experiment report DIR... [--out DIR] [--json]`: every paper claim
//! × env × optimizer × scale of the experiments in DIR..., judged by a
//! declared rule ([`rule`], docs/REPORT.md) applied to per-seed and, where
//! the experiment wrote them, per-task returns. Files: `claims.md`,
//! `claims.csv`, `claims.json` in `--out`; the table (or the JSON) on stdout.
//!
//! Files: [`data`] reads the sources, [`list`] names the comparisons,
//! [`rule`] judges them, [`table`] holds the table's rows and texts (shared
//! with [`html`], the page); this file evaluates each comparison into a row
//! and writes the files.

mod data;
mod html;
mod list;
mod rule;
mod table;

use data::{CellKey, Source, aliases};
use list::{At, Comparison, KCheck, Side};
use rule::{Kind, RuleParams, SeedPair, Verdict};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use table::{CellSide, Row, TABLE_HEADER, ks, legend, missing, seed_list, table_cells};

/// At most this many bootstrap resamples per row.
const MAX_RESAMPLES: usize = 1_000_000;
/// The key of `claims.json` that marks a folder as this command's own.
const MARKER: &str = crate::run_folder::REPORT_KEY;

/// The report's arguments.
#[derive(clap::Args)]
pub struct ReportArgs {
    /// Experiment folders (holding q1.csv … q4.csv and their *_per_task.csv)
    /// or long CSV files (`PREFIX-q1.csv`, …: the files of one prefix are one source).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Folder for claims.md, claims.csv and claims.json: new, empty, or an
    /// earlier report's [default: none, stdout only].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the JSON instead of the markdown table.
    #[arg(long)]
    json: bool,
    /// Also write `report.html` in --out: one self-contained page with each
    /// experiment's settings, the claims table, every figure and links to the
    /// cells' run folders (docs/REPORT.md). Needs --out.
    #[arg(long, requires = "out")]
    html: bool,
    /// Bootstrap resamples per row.
    #[arg(long, default_value_t = 10_000)]
    resamples: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 1)]
    bootstrap_seed: u64,
}

pub(crate) fn run(a: ReportArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        (100..=MAX_RESAMPLES).contains(&a.resamples),
        "--resamples must be between 100 and {MAX_RESAMPLES}, not {}",
        a.resamples
    );
    if let Some(out) = &a.out {
        crate::run_folder::check_out(out, &crate::run_folder::REPORT, "--out")?;
    }
    let params = RuleParams {
        resamples: a.resamples,
        seed: a.bootstrap_seed,
        ..RuleParams::default()
    };
    let sources = data::load(&a.inputs)?;
    let mut rows = Vec::new();
    for src in &sources {
        rows.extend(report_source(src, &params)?);
    }
    let json = to_json(&sources, &rows, &params)?;
    let md = markdown(&sources, &rows, &params);
    if let Some(out) = &a.out {
        crate::run_folder::claim(out, &crate::run_folder::REPORT, "--out")?;
        crate::text_file::write(&out.join("claims.md"), &md)?;
        write_csv(&out.join("claims.csv"), &rows, &params)?;
        crate::text_file::write(
            &out.join("claims.json"),
            &serde_json::to_string_pretty(&json)?,
        )?;
        if a.html {
            let page = html::page(&sources, &rows, &params, out)?;
            crate::text_file::write(&out.join(html::FILE), &page)?;
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print!("{md}");
    }
    Ok(ExitCode::SUCCESS)
}

/// A side's numbers on one seed.
#[derive(Debug, Clone, PartialEq)]
struct SeedValue {
    value: f64,
    /// (the task's parameters, its value), in task order.
    tasks: Option<Vec<(String, f64)>>,
}

/// The value of a curve at `at` (points sorted by iteration, not empty).
fn at_value(points: &[(u64, f64)], at: At) -> f64 {
    let first = points[0];
    let last = points[points.len() - 1];
    match at {
        At::First => first.1,
        At::Last => last.1,
        At::Gain => last.1 - first.1,
        At::Area if points.len() == 1 => first.1,
        At::Area => {
            let area: f64 = points
                .windows(2)
                .map(|w| (w[1].0 - w[0].0) as f64 * (w[0].1 + w[1].1) / 2.0)
                .sum();
            area / (last.0 - first.0) as f64
        }
    }
}

fn same_cell(c: &CellKey, env: &str, opt: &str, methods: &[&str], n: u64, m: u64) -> bool {
    c.env == env
        && c.optimizer == opt
        && methods.contains(&c.method.as_str())
        && c.depth == n
        && c.train_tasks == m
}

/// A side's value per seed, from the first of its measure's experiments with
/// rows for it: the per-task rows where there are, else the long rows.
fn extract(
    src: &Source,
    env: &str,
    opt: &str,
    side: &Side,
) -> anyhow::Result<BTreeMap<u64, SeedValue>> {
    let ms = &side.measure;
    let methods = [side.method];
    for &exp in ms.experiments {
        let is = |e: &str, c: &CellKey, col: &str| {
            e == exp
                && col == ms.column
                && same_cell(c, env, opt, &methods, side.depth, side.train_tasks)
        };
        // Seed → iteration → value.
        let mut long: BTreeMap<u64, BTreeMap<u64, f64>> = BTreeMap::new();
        for r in src
            .long
            .iter()
            .filter(|r| is(&r.experiment, &r.cell, &r.column))
        {
            let slot = long.entry(r.cell.seed).or_default();
            if let Some(&old) = slot.get(&r.iteration) {
                anyhow::ensure!(
                    old == r.ret,
                    "{}: two different {} rows for {} seed {} at iteration {}",
                    src.label,
                    ms.column,
                    side.label,
                    r.cell.seed,
                    r.iteration
                );
            }
            slot.insert(r.iteration, r.ret);
        }
        // Seed → iteration → task → (params, value).
        let mut tasks: data::BySeed<BTreeMap<usize, (String, f64)>> = BTreeMap::new();
        for r in src
            .tasks
            .iter()
            .filter(|r| r.split == ms.split && is(&r.experiment, &r.cell, &r.column))
        {
            let slot = tasks
                .entry(r.cell.seed)
                .or_default()
                .entry(r.iteration)
                .or_default();
            if let Some(old) = slot.get(&r.task) {
                anyhow::ensure!(
                    old.1 == r.ret,
                    "{}: two different {} rows for {} seed {}, task {}, iteration {}",
                    src.label,
                    ms.column,
                    side.label,
                    r.cell.seed,
                    r.task,
                    r.iteration
                );
            }
            slot.insert(r.task, (r.params.clone(), r.ret));
        }
        if long.is_empty() && tasks.is_empty() {
            continue;
        }
        let mut out = BTreeMap::new();
        let seeds: std::collections::BTreeSet<u64> =
            long.keys().chain(tasks.keys()).copied().collect();
        for seed in seeds {
            let v = match tasks.get(&seed) {
                Some(by_it) => {
                    let its: Vec<u64> = by_it.keys().copied().collect();
                    let first = &by_it[&its[0]];
                    // Every task at every iteration.
                    let complete = by_it.values().all(|t| {
                        t.len() == first.len() && t.keys().zip(first.keys()).all(|(x, y)| x == y)
                    });
                    anyhow::ensure!(
                        complete,
                        "{}: the per-task rows of {} seed {} ({}) lack some task at some iteration",
                        src.label,
                        side.label,
                        seed,
                        ms.column
                    );
                    let per: Vec<(String, f64)> = first
                        .iter()
                        .map(|(task, (params, _))| {
                            let pts: Vec<(u64, f64)> =
                                its.iter().map(|it| (*it, by_it[it][task].1)).collect();
                            (params.clone(), at_value(&pts, ms.at))
                        })
                        .collect();
                    let value = rule::mean(&per.iter().map(|x| x.1).collect::<Vec<_>>());
                    SeedValue {
                        value,
                        tasks: Some(per),
                    }
                }
                None => {
                    let pts: Vec<(u64, f64)> = long[&seed].iter().map(|(i, v)| (*i, *v)).collect();
                    SeedValue {
                        value: at_value(&pts, ms.at),
                        tasks: None,
                    }
                }
            };
            out.insert(seed, v);
        }
        return Ok(out);
    }
    Ok(BTreeMap::new())
}

/// K of a cell, from any row of the source that records it.
fn cell_k(src: &Source, env: &str, opt: &str, side: &Side, seed: u64) -> Option<usize> {
    let methods = aliases(side.method);
    let hit = |c: &CellKey| {
        c.seed == seed && same_cell(c, env, opt, methods, side.depth, side.train_tasks)
    };
    src.long
        .iter()
        .filter(|r| hit(&r.cell))
        .find_map(|r| r.k)
        .or_else(|| src.tasks.iter().filter(|r| hit(&r.cell)).find_map(|r| r.k))
}

/// Why a cell never left its start, if it did not: its Q2 snapshots score
/// the same on every test task (or on their mean) at every snapshot, or its
/// Q1 curve is the same at every iteration.
fn stuck(src: &Source, env: &str, opt: &str, side: &Side, seed: u64) -> Option<&'static str> {
    let methods = aliases(side.method);
    let hit = |c: &CellKey| {
        c.seed == seed && same_cell(c, env, opt, methods, side.depth, side.train_tasks)
    };
    let mut per: BTreeMap<u64, Vec<(usize, f64)>> = BTreeMap::new();
    for r in src.tasks.iter().filter(|r| {
        r.experiment == "q2" && r.column == "test_return" && r.split == "test" && hit(&r.cell)
    }) {
        per.entry(r.iteration).or_default().push((r.task, r.ret));
    }
    let flat =
        |vals: Vec<&Vec<(usize, f64)>>| vals.len() >= 2 && vals.iter().all(|v| *v == vals[0]);
    if !per.is_empty() {
        for v in per.values_mut() {
            v.sort_by_key(|x| x.0);
        }
        return flat(per.values().collect())
            .then_some("the same test return on every task at every snapshot");
    }
    let series = |exp: &str, col: &str| -> Vec<f64> {
        let mut pts: Vec<(u64, f64)> = src
            .long
            .iter()
            .filter(|r| r.experiment == exp && r.column == col && hit(&r.cell))
            .map(|r| (r.iteration, r.ret))
            .collect();
        pts.sort_by_key(|p| p.0);
        pts.into_iter().map(|p| p.1).collect()
    };
    let same = |v: Vec<f64>| v.len() >= 2 && v.iter().all(|x| *x == v[0]);
    if same(series("q2", "test_return")) {
        return Some("the same mean test return at every snapshot");
    }
    if same(series("q1", "current_return")) {
        return Some("the same training return at every iteration");
    }
    None
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = rule::mean(v);
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64;
    (m, var.sqrt())
}

/// The row of one comparison (verdict `no data` when a side has no rows).
fn evaluate(src: &Source, c: &Comparison, params: &RuleParams) -> anyhow::Result<Row> {
    let ea = extract(src, &c.env, &c.optimizer, &c.a)?;
    let eb = extract(src, &c.env, &c.optimizer, &c.b)?;
    let seeds: Vec<u64> = ea.keys().filter(|s| eb.contains_key(s)).copied().collect();
    let mut row = Row {
        source: src.label.clone(),
        question: c.question.into(),
        claim: c.claim.clone(),
        env: c.env.clone(),
        optimizer: c.optimizer.clone(),
        scale: c.scale.clone(),
        measure: c.a.measure.name.into(),
        measure_b: (c.b.measure != c.a.measure).then(|| c.b.measure.name.into()),
        short: c.a.measure.short.into(),
        short_b: (c.b.measure != c.a.measure).then(|| c.b.measure.short.into()),
        a: c.a.label.clone(),
        b: c.b.label.clone(),
        a_mean: None,
        a_std: None,
        b_mean: None,
        b_std: None,
        a_k: Vec::new(),
        b_k: Vec::new(),
        seeds: seeds.clone(),
        wins: None,
        tasks: None,
        data: String::new(),
        diff: None,
        margin: None,
        verdict: Verdict::NoData,
        reason: String::new(),
        cells: Some([CellSide::of(&c.a), CellSide::of(&c.b)]),
    };
    if ea.is_empty() || eb.is_empty() {
        let which = if ea.is_empty() { &c.a } else { &c.b };
        row.reason = format!("no rows of {} ({})", which.label, which.measure.column);
        return Ok(row);
    }
    let mut reasons: Vec<String> = Vec::new();
    let mut notes: Vec<String> = Vec::new();
    if seeds.is_empty() {
        row.verdict = Verdict::Degenerate;
        row.reason = "the two sides share no seed".into();
        return Ok(row);
    }
    let va: Vec<f64> = seeds.iter().map(|s| ea[s].value).collect();
    let vb: Vec<f64> = seeds.iter().map(|s| eb[s].value).collect();
    let (am, asd) = mean_std(&va);
    let (bm, bsd) = mean_std(&vb);
    (row.a_mean, row.a_std, row.b_mean, row.b_std) = (Some(am), Some(asd), Some(bm), Some(bsd));
    row.a_k = seeds
        .iter()
        .map(|&s| cell_k(src, &c.env, &c.optimizer, &c.a, s))
        .collect();
    row.b_k = seeds
        .iter()
        .map(|&s| cell_k(src, &c.env, &c.optimizer, &c.b, s))
        .collect();

    let per_task = seeds
        .iter()
        .all(|s| ea[s].tasks.is_some() && eb[s].tasks.is_some());
    let pairs: Vec<SeedPair> = seeds
        .iter()
        .map(|s| match (&ea[s].tasks, &eb[s].tasks) {
            (Some(ta), Some(tb)) if per_task => SeedPair::Tasks {
                paired: ta.len() == tb.len() && ta.iter().zip(tb).all(|(x, y)| x.0 == y.0),
                a: ta.iter().map(|x| x.1).collect(),
                b: tb.iter().map(|x| x.1).collect(),
            },
            _ => SeedPair::Level {
                a: ea[s].value,
                b: eb[s].value,
            },
        })
        .collect();
    row.data = if per_task {
        "per task".into()
    } else {
        "seed-level only".into()
    };
    if per_task {
        let n = |e: &BTreeMap<u64, SeedValue>| e[&seeds[0]].tasks.as_ref().map_or(0, Vec::len);
        row.tasks = Some((n(&ea), n(&eb)));
        if let Some(SeedPair::Tasks { paired: false, .. }) = pairs.first()
            && c.a.measure.split == c.b.measure.split
        {
            notes.push("tasks differ between the sides: resampled on each side".into());
        }
    }

    // Degenerate cases.
    if seeds.len() < 2 {
        reasons.push(format!("fewer than 2 seeds ({})", seeds.len()));
    }
    for side in [&c.a, &c.b] {
        if side.method == "none" {
            continue;
        }
        let why: Vec<(u64, &str)> = seeds
            .iter()
            .filter_map(|&s| stuck(src, &c.env, &c.optimizer, side, s).map(|w| (s, w)))
            .collect();
        // Degenerate when stuck on at least half the paired seeds.
        if !why.is_empty() && 2 * why.len() >= seeds.len() {
            let on: Vec<u64> = why.iter().map(|w| w.0).collect();
            reasons.push(format!(
                "{} never left its start on seed {} of {} ({})",
                side.method,
                seed_list(&on),
                seeds.len(),
                why[0].1
            ));
        } else if !why.is_empty() {
            let on: Vec<u64> = why.iter().map(|w| w.0).collect();
            notes.push(format!(
                "{} never left its start on seed {}",
                side.method,
                seed_list(&on)
            ));
        }
    }
    if pairs.iter().all(SeedPair::equal) {
        reasons.push("the two sides are equal to every digit".into());
    }
    let k_one = |ks: &[Option<usize>]| ks.iter().filter(|k| **k == Some(1)).count();
    let unknown = |ks: &[Option<usize>]| ks.iter().any(Option::is_none);
    match c.k_check {
        KCheck::None => {}
        KCheck::B => {
            if k_one(&row.b_k) == seeds.len() {
                reasons.push(format!(
                    "K = 1 on every seed: {} is its NoGrouping",
                    c.b.method
                ));
            } else if k_one(&row.b_k) > 0 {
                notes.push(format!(
                    "K = 1 on {} of {} seeds",
                    k_one(&row.b_k),
                    seeds.len()
                ));
            }
            if unknown(&row.b_k) {
                notes.push("K not recorded".into());
            }
        }
        KCheck::Both => {
            let both = seeds
                .iter()
                .enumerate()
                .filter(|(i, _)| row.a_k[*i] == Some(1) && row.b_k[*i] == Some(1))
                .count();
            if both == seeds.len() {
                reasons.push("K = 1 on both sides on every seed: the trails group nothing".into());
            } else if both > 0 {
                notes.push(format!(
                    "K = 1 on both sides on {both} of {} seeds",
                    seeds.len()
                ));
            }
            if unknown(&row.a_k) || unknown(&row.b_k) {
                notes.push("K not recorded".into());
            }
        }
    }
    if let Some(n) = c.note {
        notes.push(n.into());
    }

    let ci = rule::bootstrap(&pairs, params);
    let margin = (c.kind == Kind::Equal).then(|| params.margin * am.abs());
    let ds: Vec<f64> = pairs.iter().map(SeedPair::diff).collect();
    row.wins = Some(match margin {
        Some(mg) => ds.iter().filter(|d| d.abs() <= mg).count(),
        None => ds.iter().filter(|d| **d > 0.0).count(),
    });
    row.diff = Some(ci);
    row.margin = margin;
    row.verdict = if reasons.is_empty() {
        rule::verdict(c.kind, &ci, margin.unwrap_or(0.0))
    } else {
        Verdict::Degenerate
    };
    reasons.extend(notes);
    row.reason = reasons.join("; ");
    Ok(row)
}

/// The rows of one source: every comparison, the rank aggregates, the claims with no data.
fn report_source(src: &Source, params: &RuleParams) -> anyhow::Result<Vec<Row>> {
    let mut rows = Vec::new();
    for (env, opt) in list::env_optimizers(src) {
        let (cmps, missing) = list::comparisons(src, &env, &opt);
        let mut mine = Vec::new();
        for c in &cmps {
            mine.push(evaluate(src, c, params)?);
        }
        let aggregates = rank_aggregates(&cmps, &mine);
        rows.extend(mine);
        rows.extend(aggregates);
        for (question, claim) in missing {
            rows.push(Row {
                source: src.label.clone(),
                question: question.into(),
                claim,
                env: env.clone(),
                optimizer: opt.clone(),
                scale: String::new(),
                measure: String::new(),
                measure_b: None,
                short: String::new(),
                short_b: None,
                a: String::new(),
                b: String::new(),
                a_mean: None,
                a_std: None,
                b_mean: None,
                b_std: None,
                a_k: Vec::new(),
                b_k: Vec::new(),
                seeds: Vec::new(),
                wins: None,
                tasks: None,
                data: String::new(),
                diff: None,
                margin: None,
                verdict: Verdict::NoData,
                reason: "no cells for it in this source".into(),
                cells: None,
            });
        }
    }
    Ok(rows)
}

/// "The rank stays as m varies": per pair and measure, reproduced when the
/// rows at every m are separated the same way, reversed when one m is
/// reproduced and another reversed (the rank flips), degenerate when a row
/// is and none flips, else not separated.
fn rank_aggregates(cmps: &[Comparison], rows: &[Row]) -> Vec<Row> {
    let mut out: Vec<Row> = Vec::new();
    let mut done: Vec<(String, String)> = Vec::new();
    for (c, r) in cmps.iter().zip(rows) {
        if c.family != "q3-rank" || done.contains(&(c.claim.clone(), r.measure.clone())) {
            continue;
        }
        done.push((c.claim.clone(), r.measure.clone()));
        let group: Vec<&Row> = cmps
            .iter()
            .zip(rows)
            .filter(|(x, y)| x.family == "q3-rank" && x.claim == c.claim && y.measure == r.measure)
            .map(|(_, y)| y)
            .collect();
        let has = |v: Verdict| group.iter().any(|g| g.verdict == v);
        let verdict = if has(Verdict::Reproduced) && has(Verdict::Reversed) {
            Verdict::Reversed
        } else if group.iter().all(|g| g.verdict == Verdict::Reproduced)
            || group.iter().all(|g| g.verdict == Verdict::Reversed)
        {
            Verdict::Reproduced
        } else if has(Verdict::Degenerate) {
            Verdict::Degenerate
        } else {
            Verdict::NotSeparated
        };
        let each: Vec<String> = group
            .iter()
            .map(|g| format!("{}: {}", g.scale, g.verdict.as_str()))
            .collect();
        let mut agg = (*r).clone();
        agg.scale = "every m".into();
        agg.a_mean = None;
        agg.a_std = None;
        agg.b_mean = None;
        agg.b_std = None;
        agg.a_k = Vec::new();
        agg.b_k = Vec::new();
        agg.wins = None;
        agg.tasks = None;
        agg.diff = None;
        agg.verdict = verdict;
        agg.cells = None;
        agg.reason = format!("the rows at each m: {}", each.join("; "));
        out.push(agg);
    }
    out
}

fn num(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

fn write_csv(path: &Path, rows: &[Row], params: &RuleParams) -> anyhow::Result<()> {
    let mut csv = crate::csv_file::CsvFile::new([
        "source",
        "question",
        "claim",
        "env",
        "optimizer",
        "scale",
        "measure",
        "measure_b",
        "a",
        "b",
        "a_mean",
        "a_std",
        "b_mean",
        "b_std",
        "a_k",
        "b_k",
        "seeds",
        "wins",
        "tasks_a",
        "tasks_b",
        "data",
        "diff",
        "ci_low",
        "ci_high",
        "margin",
        "verdict",
        "reason",
        "rule",
    ])?;
    let rule = params.short();
    for r in rows {
        csv.row([
            r.source.clone(),
            r.question.clone(),
            r.claim.clone(),
            r.env.clone(),
            r.optimizer.clone(),
            r.scale.clone(),
            r.measure.clone(),
            r.measure_b.clone().unwrap_or_default(),
            r.a.clone(),
            r.b.clone(),
            num(r.a_mean),
            num(r.a_std),
            num(r.b_mean),
            num(r.b_std),
            ks(&r.a_k),
            ks(&r.b_k),
            r.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(" "),
            r.wins.map_or(String::new(), |w| w.to_string()),
            r.tasks.map_or(String::new(), |t| t.0.to_string()),
            r.tasks.map_or(String::new(), |t| t.1.to_string()),
            r.data.clone(),
            num(r.diff.map(|d| d.mean)),
            num(r.diff.map(|d| d.low)),
            num(r.diff.map(|d| d.high)),
            num(r.margin),
            r.verdict.as_str().into(),
            r.reason.clone(),
            rule.clone(),
        ])?;
    }
    csv.write(path)
}

fn to_json(
    sources: &[Source],
    rows: &[Row],
    params: &RuleParams,
) -> anyhow::Result<serde_json::Value> {
    Ok(serde_json::json!({
        MARKER: 1,
        "rule": params.describe(),
        "rule_params": params,
        "sources": sources.iter().map(|s| serde_json::json!({"label": s.label, "files": s.files})).collect::<Vec<_>>(),
        "rows": rows,
    }))
}

fn markdown(sources: &[Source], rows: &[Row], params: &RuleParams) -> String {
    let mut md = String::from("# Claims, judged by a rule\n\n");
    let _ = writeln!(
        md,
        "Generated by `maple experiment report` (docs/REPORT.md); do not edit by hand.\n"
    );
    for src in sources {
        let mine: Vec<&Row> = rows.iter().filter(|r| r.source == src.label).collect();
        let _ = writeln!(md, "## {}\n", src.label);
        let _ = writeln!(
            md,
            "Files: {}.\n",
            src.files
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(md, "Rule: {}.\n", params.describe());
        let legend = legend(&mine);
        if !legend.is_empty() {
            let items: Vec<String> = legend.iter().map(|(s, n)| format!("*{s}*: {n}")).collect();
            let _ = writeln!(md, "Measures: {}.\n", items.join("; "));
        }
        let _ = writeln!(
            md,
            "| {} |\n| --- | --- | --- | --- | --- | --- | ---: | ---: | ---: | --- | --- | --- | --- |",
            TABLE_HEADER.join(" | ")
        );
        for r in mine.iter().filter(|r| r.verdict != Verdict::NoData) {
            let mut cells = table_cells(r);
            cells[1] = cells[1].replace('|', "\\|");
            cells[11] = format!("**{}**", cells[11]);
            cells[12] = cells[12].replace('|', "\\|");
            let _ = writeln!(md, "| {} |", cells.join(" | "));
        }
        let missing = missing(&mine);
        if !missing.is_empty() {
            let _ = writeln!(md, "\nNo data: {}.", missing.join("; "));
        }
        md.push('\n');
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_area_is_the_curve_mean_height_and_the_gain_last_minus_first() {
        let pts = [(0, 0.0), (2, 2.0), (4, 2.0)];
        assert_eq!(at_value(&pts, At::Area), 1.5);
        assert_eq!(at_value(&pts, At::Gain), 2.0);
        assert_eq!(at_value(&pts, At::First), 0.0);
        assert_eq!(at_value(&pts, At::Last), 2.0);
        assert_eq!(at_value(&[(3, 7.0)], At::Area), 7.0);
    }

    #[test]
    fn measure_names_say_which_column_and_which_point() {
        for m in [
            &list::Q1_FINAL,
            &list::Q1_AREA,
            &list::Q1_TRAIN,
            &list::Q2_FINAL,
            &list::Q4_START,
        ] {
            assert!(m.name.starts_with(m.column), "{}", m.name);
        }
        let _: &list::Measure = &list::Q2_GAIN;
    }
}
