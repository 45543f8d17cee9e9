//! `maple experiment q1`: training curves (mean return over the training tasks
//! against iteration and against env steps) of MAPLE-P, MAPLE-R, LSTM and Single.

use super::cells::{Cell, CellResult};
use super::common::{CommonArgs, header, who};
use super::per_task::{self, PerTaskCsv};
use super::report::{self, LongCsv};
use maple_core::maple::Method;
use std::process::ExitCode;

/// Q1: training curves.
#[derive(clap::Args)]
pub struct Q1Args {
    #[command(flatten)]
    common: CommonArgs,
}

const Q1_METHODS: [Method; 4] = [Method::MapleP, Method::MapleR, Method::Lstm, Method::Single];

pub(super) fn run(a: Q1Args) -> anyhow::Result<ExitCode> {
    let c = &a.common;
    let (base, optimizers) = c.check()?;
    let mut list = Vec::new();
    for &o in &optimizers {
        for m in Q1_METHODS {
            for &s in &c.grid.seeds {
                list.push(Cell::new(&base, m, o, s));
            }
        }
    }
    let results = c.folder().run(&list, None)?;
    let all: Vec<&CellResult> = results.iter().collect();
    let mut long = LongCsv::new()?;
    for r in &all {
        long.add("q1", r, true)?;
    }
    long.write(&c.out.join("q1.csv"))?;
    let names = super::cells::param_names(&base, &c.plugins)?;
    let mut per = PerTaskCsv::new(&names)?;
    for r in &all {
        if let Ok(d) = &r.outcome {
            let method = r.cell.cfg.method.to_string();
            per.train(&who("q1", r, &method), d)?;
        }
    }
    per.write(&c.out.join(per_task::file_name("q1")))?;
    let header = header("q1", c, &base);
    let scale = format!(
        "m = {}, N = {}, T ≤ {}, {}",
        base.train_tasks,
        base.depth,
        base.iterations,
        report::seeds(c.grid.seeds.len())
    );
    let json = report::write_table(
        &c.out.join("q1_table"),
        &format!("Q1 on {}: training returns ({scale})", c.env),
        header,
        &report::table(&all),
    )?;
    let method = |r: &CellResult| r.cell.cfg.method.to_string();
    for (stem, steps) in [("q1_iterations", false), ("q1_env_steps", true)] {
        report::curve_figure(
            &format!("Q1 on {}: training curves ({scale})", c.env),
            &all,
            steps,
            method,
        )
        .save(&c.out.join(stem))?;
    }
    c.finish(&json, "q1_table.md")
}
