//! The per-task file of an experiment (`q1_per_task.csv`, …): one row per
//! cell, task and point, training tasks (the meta-policy's final return on
//! each, from the cell's `train_tasks.csv`, with its group) and test tasks
//! (the return on each unseen task, from `test_score.json`, `test_curve.json`
//! or `finetune.json`; for MAPLE and NoGrouping with the group that served
//! it), with the task's parameters. Everything comes from
//! files in the cell folders, so a resumed experiment writes the same bytes.
//! `maple experiment report` reads it for the confidence intervals over tasks.

use super::cells::{CellData, TestTasks};
use crate::config::RunConfig;
use crate::csv_file::CsvFile;
use std::path::Path;

/// The columns before the task parameters (one column each, named by the plugin).
pub(crate) const PER_TASK_HEADER: [&str; 14] = [
    "experiment",
    "env",
    "optimizer",
    "method",
    "seed",
    "depth",
    "train_tasks",
    "k",
    "column",
    "iteration",
    "split",
    "task",
    "group",
    "return",
];

/// The file name of an experiment's per-task file (`q1` → `q1_per_task.csv`).
pub(crate) fn file_name(experiment: &str) -> String {
    format!("{experiment}_per_task.csv")
}

/// The rows of a per-task file.
pub(crate) struct PerTaskCsv {
    csv: CsvFile,
    params: usize,
}

/// Who a row is about: the experiment (`q1`, `q3-depth`, …), the cell's
/// settings, the method as the experiment names it, and its K.
pub(crate) struct Who<'a> {
    pub experiment: &'a str,
    pub cfg: &'a RunConfig,
    pub method: &'a str,
    pub k: Option<usize>,
}

impl PerTaskCsv {
    /// A file whose task parameters are named `names`.
    pub fn new(names: &[String]) -> anyhow::Result<Self> {
        let header = PER_TASK_HEADER
            .iter()
            .map(|s| s.to_string())
            .chain(names.iter().cloned());
        Ok(Self {
            csv: CsvFile::new(header)?,
            params: names.len(),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn row(
        &mut self,
        who: &Who<'_>,
        column: &str,
        iteration: u64,
        split: &str,
        task: usize,
        group: &str,
        ret: f64,
        params: impl Iterator<Item = String>,
    ) -> anyhow::Result<()> {
        let c = who.cfg;
        let fixed = [
            who.experiment.to_string(),
            c.env.clone(),
            c.optimizer.to_string(),
            who.method.to_string(),
            c.seed.to_string(),
            c.depth.to_string(),
            c.train_tasks.to_string(),
            super::report::opt_k(who.k),
            column.to_string(),
            iteration.to_string(),
            split.to_string(),
            task.to_string(),
            group.to_string(),
            ret.to_string(),
        ];
        self.csv.row(fixed.into_iter().chain(params))
    }

    /// The training tasks of a cell: column `train_return`, iteration the
    /// curve's last, each task's group.
    pub fn train(&mut self, who: &Who<'_>, d: &CellData) -> anyhow::Result<()> {
        let last = d.curve.last().map_or(0, |p| p.0);
        for (i, t) in d.train_tasks.iter().enumerate() {
            anyhow::ensure!(
                t.params.len() == self.params,
                "the train_tasks.csv of cell {}-{}-s{} has {} task parameters, the env {}",
                who.method,
                who.cfg.optimizer,
                who.cfg.seed,
                t.params.len(),
                self.params
            );
            self.row(
                who,
                super::report::TRAIN,
                last,
                "train",
                i,
                &t.group,
                t.ret,
                t.params.iter().cloned(),
            )?;
        }
        Ok(())
    }

    /// The return of a cell on each test task at one point (`iteration`),
    /// with the group that served it where the method's training rows carry
    /// groups (MAPLE and NoGrouping) and `groups` records them (cells scored
    /// by builds before groups were recorded leave the column empty, as does
    /// a fine-tune, which runs one policy per task).
    pub fn test(
        &mut self,
        who: &Who<'_>,
        column: &str,
        iteration: u64,
        test: &TestTasks,
        returns: &[f64],
        groups: &[usize],
    ) -> anyhow::Result<()> {
        anyhow::ensure!(
            returns.len() == test.tasks.len(),
            "{} returns for {} test tasks",
            returns.len(),
            test.tasks.len()
        );
        let grouped = who.cfg.method.uses_trails() && groups.len() == returns.len();
        for (i, (task, &ret)) in test.tasks.iter().zip(returns).enumerate() {
            anyhow::ensure!(
                task.len() == self.params,
                "a test task of {} parameters, the env has {}",
                task.len(),
                self.params
            );
            let group = if grouped {
                groups[i].to_string()
            } else {
                String::new()
            };
            self.row(
                who,
                column,
                iteration,
                "test",
                i,
                &group,
                ret,
                task.iter().map(f64::to_string),
            )?;
        }
        Ok(())
    }

    pub fn write(self, path: &Path) -> anyhow::Result<()> {
        self.csv.write(path)
    }
}
