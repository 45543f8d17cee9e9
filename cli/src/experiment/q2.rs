//! `maple experiment q2`: test curves. Every cell (MAPLE-P, MAPLE-R, LSTM,
//! Single) trains with `snapshot_every = K`, so its run folder holds the
//! meta-policy at iteration 0, K, 2K, …, T (`snapshots/`); each snapshot is
//! scored by reuse on the experiment's unseen test tasks, the same for every
//! method and seed (Single's as Neighbor). Scores are kept per cell in
//! `test_curve.json`, one point at a time, so a killed run resumes where it
//! stood. Files: `q2.csv`, `q2_per_task.csv` (each snapshot's return on each
//! test task, and the final return on each training task),
//! `q2_table.{csv,json,md}`, `test_tasks.csv`,
//! `q2_test_curve` (SVG and PNG).

use super::cells::{Cell, CellResult, TestTasks};
use super::common::{self, CommonArgs, TEST_LABEL};
use super::curves;
use super::per_task::{self, PerTaskCsv, Who};
use anyhow::Context;
use maple_core::maple::{MetaPolicy, Method};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::process::ExitCode;

/// Q2: the meta-policy after iteration t, scored on unseen tasks.
#[derive(clap::Args)]
pub struct Q2Args {
    #[command(flatten)]
    common: CommonArgs,
    /// K: a snapshot of every meta-policy at iteration 0, K, 2K, …, T.
    #[arg(long, default_value_t = 5)]
    snapshot_every: u64,
    #[command(flatten)]
    test: super::cells::TestTaskArgs,
}

const METHODS: [Method; 4] = [Method::MapleP, Method::MapleR, Method::Lstm, Method::Single];

/// The column and its meaning in `q2.csv`.
const COLUMN: &str = "test_return";
const MEANING: &str = "the meta-policy as it stood after this iteration of its searches (snapshots/iter-NNNN.json), mean return on the experiment's unseen test tasks (maple reuse; single = Neighbor); env_steps: the run's up to that iteration; wall_s: none";

/// A cell's scored snapshots (`test_curve.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TestCurve {
    test: TestTasks,
    points: Vec<TestPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TestPoint {
    iteration: u64,
    /// The run's env steps up to the snapshot.
    env_steps: u64,
    returns: Vec<f64>,
    /// The group whose policy ran on each test task ([`TestScore::groups`]).
    ///
    /// [`TestScore::groups`]: super::cells::TestScore
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    groups: Vec<usize>,
    mean_return: f64,
}

pub(super) fn run(a: Q2Args) -> anyhow::Result<ExitCode> {
    let c = &a.common;
    let (mut base, optimizers) = c.check()?;
    anyhow::ensure!(
        (1..=1_000_000).contains(&a.snapshot_every),
        "--snapshot-every must be between 1 and 1000000, not {}",
        a.snapshot_every
    );
    base.snapshot_every = a.snapshot_every;
    let test = a.test.draw(&base, &c.plugins, TEST_LABEL)?;
    let mut list = Vec::new();
    for &o in &optimizers {
        for m in METHODS {
            for &s in &c.grid.seeds {
                list.push(Cell::new(&base, m, o, s));
            }
        }
    }
    let folder = c.folder();
    let results = folder.run(&list, None)?;
    let registry = folder.registry(&list)?;
    let pool = crate::limits::thread_pool("--threads", base.threads)?;
    let n = results.len();
    let names = super::cells::param_names(&base, &c.plugins)?;
    let mut per = PerTaskCsv::new(&names)?;
    let mut all = Vec::new();
    for (i, r) in results.iter().enumerate() {
        let tag = format!("[{}/{n}] {}", i + 1, r.cell.name);
        let points = match &r.outcome {
            Err(reason) => Err(reason.clone()),
            Ok(_) => {
                let dir = folder.out.join("runs").join(&r.cell.name);
                let factory = r.cell.cfg.factory(&registry)?;
                Ok(score_snapshots(&dir, &test, factory, &pool, &tag)?)
            }
        };
        let k = r.outcome.as_ref().ok().and_then(|d| d.k);
        if let (Ok(d), Ok(points)) = (&r.outcome, &points) {
            let method = super::cells::reuse_label(r.cell.cfg.method);
            let who = Who {
                experiment: "q2",
                cfg: &r.cell.cfg,
                method: &method,
                k,
            };
            per.train(&who, d)?;
            for q in points {
                per.test(&who, COLUMN, q.iteration, &test, &q.returns, &q.groups)?;
            }
        }
        all.push(curves::SeedCurve {
            cfg: r.cell.cfg.clone(),
            method: super::cells::reuse_label(r.cell.cfg.method),
            k,
            points: points.map(|p| {
                p.into_iter()
                    .map(|q| curves::Point {
                        iteration: q.iteration,
                        env_steps: q.env_steps,
                        wall_s: None,
                        ret: q.mean_return,
                    })
                    .collect()
            }),
        });
    }
    per.write(&c.out.join(per_task::file_name("q2")))?;
    write_files(&a, &base, &test, &results, &all)
}

fn write_files(
    a: &Q2Args,
    base: &crate::config::RunConfig,
    test: &TestTasks,
    _results: &[CellResult],
    all: &[curves::SeedCurve],
) -> anyhow::Result<ExitCode> {
    let c = &a.common;
    let names = super::cells::param_names(base, &c.plugins)?;
    super::report::write_test_tasks(&c.out.join("test_tasks.csv"), &names, test)?;
    curves::write_long(&c.out.join("q2.csv"), "q2", COLUMN, MEANING, all)?;
    let scale = format!(
        "m = {}, N = {}, T ≤ {}, a snapshot every {} iterations, {} unseen test tasks, {}",
        base.train_tasks,
        base.depth,
        base.iterations,
        a.snapshot_every,
        a.test.test_tasks,
        super::report::seeds(c.grid.seeds.len())
    );
    let mut header = common::header("q2", c, base);
    header["snapshot_every"] = serde_json::json!(a.snapshot_every);
    a.test.record(&mut header);
    let json = curves::write_table(
        &c.out.join("q2_table"),
        &format!(
            "Q2 on {}: test return of the meta-policy at its first and last snapshot ({scale})",
            c.env
        ),
        header,
        all,
    )?;
    curves::figure(
        &format!("Q2 on {}: test curves ({scale})", c.env),
        "iteration of the policy searches",
        "test return (mean ± std over seeds)",
        all,
    )
    .save(&c.out.join("q2_test_curve"))?;
    c.finish(&json, "q2_table.md")
}

/// The snapshots of a run folder: (iteration, env steps) from `snapshots/index.csv`.
fn snapshot_index(dir: &Path) -> anyhow::Result<Vec<(u64, u64)>> {
    let path = dir.join("snapshots").join("index.csv");
    let mut reader = csv::Reader::from_path(&path).with_context(|| {
        format!(
            "cannot read {} (was the run trained with snapshot_every?)",
            path.display()
        )
    })?;
    let mut out = Vec::new();
    for row in reader.records() {
        let row = row.with_context(|| format!("{} is malformed", path.display()))?;
        let num = |i: usize| -> anyhow::Result<u64> {
            row.get(i)
                .and_then(|v| v.parse().ok())
                .with_context(|| format!("{} is malformed", path.display()))
        };
        out.push((num(0)?, num(1)?));
    }
    anyhow::ensure!(!out.is_empty(), "{} lists no snapshot", path.display());
    Ok(out)
}

/// Every snapshot of the cell in `dir` scored on `test`, from
/// `test_curve.json` where it was scored on the same tasks, else by reuse
/// (the file is rewritten after each point).
fn score_snapshots(
    dir: &Path,
    test: &TestTasks,
    factory: std::sync::Arc<dyn maple_core::env::EnvFactory>,
    pool: &rayon::ThreadPool,
    tag: &str,
) -> anyhow::Result<Vec<TestPoint>> {
    let path = dir.join("test_curve.json");
    let mut curve = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<TestCurve>(&t).ok())
        .filter(|c| c.test == *test)
        .unwrap_or(TestCurve {
            test: test.clone(),
            points: Vec::new(),
        });
    let index = snapshot_index(dir)?;
    curve.points.retain(|p| {
        index
            .iter()
            .any(|&(t, s)| t == p.iteration && s == p.env_steps)
    });
    for &(t, steps) in &index {
        if curve.points.iter().any(|p| p.iteration == t) {
            continue;
        }
        let meta = MetaPolicy::load(&crate::run_folder::snapshot_path(dir, t))?;
        let (results, _) = pool.install(|| {
            maple_core::maple::reuse(
                &meta,
                factory.clone(),
                &test.tasks,
                test.episodes,
                test.seed,
            )
        })?;
        let returns: Vec<f64> = results.iter().map(|r| r.ret).collect();
        let mean_return = crate::stats::mean(&returns);
        eprintln!("{tag}: snapshot {t}: test return {mean_return:.2}");
        curve.points.push(TestPoint {
            iteration: t,
            env_steps: steps,
            returns,
            groups: results.iter().map(|r| r.group).collect(),
            mean_return,
        });
        crate::text_file::write(&path, &serde_json::to_string_pretty(&curve)?)?;
    }
    curve.points.sort_by_key(|p| p.iteration);
    Ok(curve.points)
}
