//! `maple experiment q3`: depth N (MAPLE-P/R), grouping (MAPLE-P/R against
//! NoGrouping-P/R) and the number of training tasks m (MAPLE-P/R), train and
//! test returns.

use super::cells::{self, Cell, CellData, CellResult};
use super::common::{CommonArgs, MAX_SWEEP, TEST_LABEL, header, who};
use super::per_task::{self, PerTaskCsv};
use super::report::{self, LongCsv};
use maple_core::maple::Method;
use std::process::ExitCode;

/// Q3: depth, grouping and training-task sweeps.
#[derive(clap::Args)]
pub struct Q3Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Which sweeps to run.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "depth,grouping,tasks"
    )]
    sweeps: Vec<Sweep>,
    /// N values of the depth sweep (MAPLE-P/R, at the base m).
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,8")]
    depths: Vec<u64>,
    /// m values of the training-task sweep (MAPLE-P/R and the LSTM, at the base N).
    #[arg(long, value_delimiter = ',', default_value = "5,10,20,40")]
    task_counts: Vec<usize>,
    #[command(flatten)]
    test: super::cells::TestTaskArgs,
}

/// One sweep of Q3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Sweep {
    /// N over --depths, MAPLE-P and MAPLE-R.
    Depth,
    /// MAPLE-P/R against NoGrouping-P/R at the base N and m.
    Grouping,
    /// m over --task-counts, MAPLE-P, MAPLE-R and the LSTM.
    Tasks,
}

impl Sweep {
    fn name(self) -> &'static str {
        match self {
            Self::Depth => "q3-depth",
            Self::Grouping => "q3-grouping",
            Self::Tasks => "q3-tasks",
        }
    }
}

const MAPLE: [Method; 2] = [Method::MapleP, Method::MapleR];
/// The paper's claim on m is "more tasks help MAPLE and the LSTM", and that
/// the order LSTM < MAPLE-R < MAPLE-P stays as m varies: both need the LSTM.
const TASKS: [Method; 3] = [Method::MapleP, Method::MapleR, Method::Lstm];
const GROUPING: [Method; 4] = [
    Method::MapleP,
    Method::MapleR,
    Method::NogroupingP,
    Method::NogroupingR,
];

pub(super) fn run(a: Q3Args) -> anyhow::Result<ExitCode> {
    let c = &a.common;
    let (base, optimizers) = c.check()?;
    let sweeps = cells::distinct(&a.sweeps, "--sweeps")?;
    let depths = cells::distinct(&a.depths, "--depths")?;
    let counts = cells::distinct(&a.task_counts, "--task-counts")?;
    anyhow::ensure!(
        depths.len() <= MAX_SWEEP && counts.len() <= MAX_SWEEP,
        "--depths and --task-counts take at most {MAX_SWEEP} values each"
    );
    anyhow::ensure!(
        depths.iter().all(|&n| n >= 1),
        "--depths must be at least 1 each"
    );
    anyhow::ensure!(
        counts.iter().all(|&m| m >= 1),
        "--task-counts must be at least 1 each"
    );
    let test = a.test.draw(&base, &c.plugins, TEST_LABEL)?;

    // (sweep, cell); cells shared by sweeps (same folder name) run once.
    let mut planned: Vec<(Sweep, Cell)> = Vec::new();
    for &sweep in &sweeps {
        for &o in &optimizers {
            let mut add = |cfg: &crate::config::RunConfig, methods: &[Method]| {
                for &m in methods {
                    for &s in &c.grid.seeds {
                        planned.push((sweep, Cell::new(cfg, m, o, s)));
                    }
                }
            };
            match sweep {
                Sweep::Depth => {
                    for &n in &depths {
                        add(
                            &crate::config::RunConfig {
                                depth: n,
                                ..base.clone()
                            },
                            &MAPLE,
                        );
                    }
                }
                Sweep::Grouping => add(&base, &GROUPING),
                Sweep::Tasks => {
                    for &m in &counts {
                        add(
                            &crate::config::RunConfig {
                                train_tasks: m,
                                ..base.clone()
                            },
                            &TASKS,
                        );
                    }
                }
            }
        }
    }
    let mut unique: Vec<Cell> = Vec::new();
    for (_, cell) in &planned {
        if !unique.iter().any(|u| u.name == cell.name) {
            unique.push(cell.clone());
        }
    }
    let results = c.folder().run(&unique, Some(&test))?;
    let of = |name: &str| results.iter().find(|r| r.cell.name == name);

    let names = super::cells::param_names(&base, &c.plugins)?;
    report::write_test_tasks(&c.out.join("test_tasks.csv"), &names, &test)?;
    let mut long = LongCsv::new()?;
    let mut per = PerTaskCsv::new(&names)?;
    let mut all: Vec<&CellResult> = Vec::new();
    for &sweep in &sweeps {
        let mine: Vec<&CellResult> = planned
            .iter()
            .filter(|(s, _)| *s == sweep)
            .filter_map(|(_, cell)| of(&cell.name))
            .collect();
        for r in &mine {
            long.add(sweep.name(), r, false)?;
            if let Ok(d) = &r.outcome {
                let method = r.cell.cfg.method.to_string();
                let w = who(sweep.name(), r, &method);
                per.train(&w, d)?;
                if let Some(t) = &d.test {
                    let last = d.curve.last().map_or(0, |p| p.0);
                    per.test(&w, report::TEST, last, &t.test, &t.returns, &t.groups)?;
                }
            }
            if !all.iter().any(|x| x.cell.name == r.cell.name) {
                all.push(r);
            }
        }
        let scale = format!(
            "T ≤ {}, {} unseen test tasks, {}",
            base.iterations,
            a.test.test_tasks,
            report::seeds(c.grid.seeds.len())
        );
        let train = |d: &CellData| Some(d.train_return);
        let test_of = |d: &CellData| d.test.as_ref().map(|t| t.mean_return);
        let is = |m: Method| move |r: &CellResult| r.cell.cfg.method == m;
        let (p, r, l) = (is(Method::MapleP), is(Method::MapleR), is(Method::Lstm));
        let maple: [report::SweepMethod<'_>; 2] = [("maple-p", &p), ("maple-r", &r)];
        let tasks: [report::SweepMethod<'_>; 3] = [("maple-p", &p), ("maple-r", &r), ("lstm", &l)];
        let values: [report::SweepValue<'_>; 2] = [("train", &train), ("test", &test_of)];
        let y = "mean return (mean ± std over seeds)";
        match sweep {
            Sweep::Depth => report::sweep_figure(
                &format!(
                    "Q3 on {}: depth N of the shallow trails (m = {}, {scale})",
                    c.env, base.train_tasks
                ),
                "N (iterations of each shallow trail)",
                y,
                &mine,
                |r| r.cell.cfg.depth as f64,
                &maple,
                &values,
            )
            .save(&c.out.join("q3_depth"))?,
            Sweep::Tasks => report::sweep_figure(
                &format!(
                    "Q3 on {}: number of training tasks m (N = {}, {scale})",
                    c.env, base.depth
                ),
                "m (training tasks)",
                y,
                &mine,
                |r| r.cell.cfg.train_tasks as f64,
                &tasks,
                &values,
            )
            .save(&c.out.join("q3_tasks"))?,
            Sweep::Grouping => report::point_figure(
                &format!(
                    "Q3 on {}: grouping, test return (m = {}, N = {}, {scale})",
                    c.env, base.train_tasks, base.depth
                ),
                "mean return over test tasks",
                &mine,
                |r| r.cell.cfg.method.to_string(),
                test_of,
            )
            .save(&c.out.join("q3_grouping"))?,
        }
    }
    long.write(&c.out.join("q3.csv"))?;
    per.write(&c.out.join(per_task::file_name("q3")))?;
    let mut header = header("q3", c, &base);
    header["sweeps"] = serde_json::json!(sweeps.iter().map(|s| s.name()).collect::<Vec<_>>());
    header["depths"] = serde_json::json!(depths);
    header["task_counts"] = serde_json::json!(counts);
    a.test.record(&mut header);
    let json = report::write_table(
        &c.out.join("q3_table"),
        &format!(
            "Q3 on {}: train and test returns ({} unseen test tasks, {})",
            c.env,
            a.test.test_tasks,
            report::seeds(c.grid.seeds.len())
        ),
        header,
        &report::table(&all),
    )?;
    c.finish(&json, "q3_table.md")
}
