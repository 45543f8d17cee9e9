//! What the report reads: the long CSVs of experiments (`q1.csv` … `q4.csv`,
//! or files named `PREFIX-q1.csv`, `PREFIX-q3-depth.csv`, …) and, where they
//! exist, their per-task files (`q1_per_task.csv`, `PREFIX-q1_per_task.csv`).
//!
//! A *source* is one experiment folder, or the files of one prefix: the
//! files `swimmer-3seeds-q1.csv` and `swimmer-3seeds-q2.csv` are one
//! source (`swimmer-3seeds`), as the cells of one `--out` folder are. A file
//! whose name has no such suffix is a source of its own.

use anyhow::{Context, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The experiment files of a folder, in the order they are read.
const EXPERIMENTS: [&str; 4] = ["q1", "q2", "q3", "q4"];
/// File-name suffixes that make a file part of its prefix's source.
const SUFFIXES: [&str; 8] = [
    "q1",
    "q2",
    "q3",
    "q4",
    "q3-depth",
    "q3-grouping",
    "q3-tasks",
    "q3-sweeps",
];

/// One row of a long CSV (the columns the report uses).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LongRow {
    pub experiment: String,
    pub cell: CellKey,
    pub k: Option<usize>,
    pub column: String,
    pub iteration: u64,
    pub ret: f64,
}

/// One row of a per-task file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TaskRow {
    pub experiment: String,
    pub cell: CellKey,
    pub k: Option<usize>,
    pub column: String,
    pub iteration: u64,
    pub split: String,
    pub task: usize,
    /// The task's parameters as written, joined: two sides hold the same
    /// tasks when these agree.
    pub params: String,
    pub ret: f64,
}

/// Which cell a row is about. `method` is as the experiment names it
/// (`neighbor` for Single's cells in Q2 and Q4).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub(crate) struct CellKey {
    pub env: String,
    pub optimizer: String,
    pub method: String,
    pub seed: u64,
    pub depth: u64,
    pub train_tasks: u64,
}

/// Method names of one cell across experiments (Q2 and Q4 call Single's cells neighbor).
pub(crate) fn aliases(method: &str) -> &[&str] {
    match method {
        "single" | "neighbor" => &["single", "neighbor"],
        "maple-p" => &["maple-p"],
        "maple-r" => &["maple-r"],
        "lstm" => &["lstm"],
        "nogrouping-p" => &["nogrouping-p"],
        "nogrouping-r" => &["nogrouping-r"],
        _ => &[],
    }
}

/// What the report reads from one source.
#[derive(Debug, Clone, Default)]
pub(crate) struct Source {
    /// How the tables name it: the folder, or `DIR/PREFIX`.
    pub label: String,
    /// The folder its files are in (where its figures and `runs/` sit).
    pub dir: PathBuf,
    /// The prefix of its files' names (`swimmer-3seeds` of
    /// `swimmer-3seeds-q1.csv`); None for a folder's `q1.csv` ….
    pub prefix: Option<String>,
    /// The files read, as given.
    pub files: Vec<String>,
    pub long: Vec<LongRow>,
    pub tasks: Vec<TaskRow>,
}

/// The sources of `inputs` (folders or files), in order of first appearance.
pub(crate) fn load(inputs: &[PathBuf]) -> anyhow::Result<Vec<Source>> {
    // (label, dir, prefix, long files), grouped by label.
    type Group = (String, PathBuf, Option<String>, Vec<PathBuf>);
    let mut groups: Vec<Group> = Vec::new();
    let mut add =
        |(label, dir, prefix): (String, PathBuf, Option<String>), file: PathBuf| match groups
            .iter_mut()
            .find(|g| g.0 == label)
        {
            Some(g) => {
                if !g.3.contains(&file) {
                    g.3.push(file);
                }
            }
            None => groups.push((label, dir, prefix, vec![file])),
        };
    for input in inputs {
        if input.is_dir() {
            let files: Vec<PathBuf> = EXPERIMENTS
                .iter()
                .map(|e| input.join(format!("{e}.csv")))
                .filter(|p| p.is_file())
                .collect();
            if files.is_empty() {
                bail!(
                    "{} holds no experiment CSV (q1.csv, q2.csv, q3.csv or q4.csv)",
                    input.display()
                );
            }
            for f in files {
                add((input.display().to_string(), input.clone(), None), f);
            }
        } else if input.is_file() {
            add(source_of(input), input.clone());
        } else {
            bail!("{} does not exist", input.display());
        }
    }
    groups
        .into_iter()
        .map(|(label, dir, prefix, files)| {
            let mut s = Source {
                label,
                dir,
                prefix,
                ..Source::default()
            };
            for f in &files {
                s.files.push(f.display().to_string());
                s.long.extend(read_long(f)?);
                let per = per_task_path(f);
                if per.is_file() {
                    s.files.push(per.display().to_string());
                    s.tasks.extend(read_tasks(&per)?);
                }
            }
            Ok(s)
        })
        .collect()
}

/// The source of a file, (label, folder, prefix): `DIR/PREFIX` for
/// `DIR/PREFIX-q1.csv` and the like, `DIR` (no prefix) for `DIR/q1.csv`,
/// else the path without `.csv` (the stem its prefix).
fn source_of(file: &Path) -> (String, PathBuf, Option<String>) {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = file.parent().unwrap_or(Path::new("")).to_path_buf();
    if SUFFIXES.contains(&stem.as_str()) {
        return (dir.display().to_string(), dir, None);
    }
    let prefix = SUFFIXES
        .iter()
        .find_map(|suffix| stem.strip_suffix(&format!("-{suffix}")))
        .unwrap_or(&stem)
        .to_string();
    (dir.join(&prefix).display().to_string(), dir, Some(prefix))
}

#[cfg(test)]
fn label_of(file: &Path) -> String {
    source_of(file).0
}

/// `X_per_task.csv` beside `X.csv`.
fn per_task_path(file: &Path) -> PathBuf {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    file.with_file_name(format!("{stem}_per_task.csv"))
}

/// A CSV's header and the position of each named column.
struct Columns {
    path: String,
    names: Vec<String>,
}

impl Columns {
    fn of(path: &Path, reader: &mut csv::Reader<std::fs::File>) -> anyhow::Result<Self> {
        let names = reader
            .headers()
            .with_context(|| format!("{} is malformed: no header row", path.display()))?
            .iter()
            .map(str::to_string)
            .collect();
        Ok(Self {
            path: path.display().to_string(),
            names,
        })
    }

    fn need(&self, name: &str) -> anyhow::Result<usize> {
        self.names.iter().position(|n| n == name).with_context(|| {
            format!(
                "{} lacks the column `{name}` (is it a long CSV of `maple experiment`?)",
                self.path
            )
        })
    }

    fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}

/// A field of a row, parsed, or an error naming the file, row and column.
fn field<T: std::str::FromStr>(
    cols: &Columns,
    row: &csv::StringRecord,
    line: usize,
    i: usize,
) -> anyhow::Result<T> {
    let text = row.get(i).unwrap_or("");
    text.parse().map_err(|_| {
        anyhow::anyhow!(
            "{} row {line}: `{}` is not a valid {} (`{text}`)",
            cols.path,
            cols.names[i],
            std::any::type_name::<T>()
                .rsplit("::")
                .next()
                .unwrap_or("value")
        )
    })
}

/// An optional count: empty is none.
fn opt_field(
    cols: &Columns,
    row: &csv::StringRecord,
    line: usize,
    i: Option<usize>,
) -> anyhow::Result<Option<usize>> {
    match i {
        Some(i) if !row.get(i).unwrap_or("").is_empty() => Ok(Some(field(cols, row, line, i)?)),
        _ => Ok(None),
    }
}

fn reader(path: &Path) -> anyhow::Result<csv::Reader<std::fs::File>> {
    csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))
}

/// The cell columns of a row.
struct CellColumns([usize; 6]);

impl CellColumns {
    fn of(cols: &Columns) -> anyhow::Result<Self> {
        Ok(Self([
            cols.need("env")?,
            cols.need("optimizer")?,
            cols.need("method")?,
            cols.need("seed")?,
            cols.need("depth")?,
            cols.need("train_tasks")?,
        ]))
    }

    fn key(&self, cols: &Columns, row: &csv::StringRecord, line: usize) -> anyhow::Result<CellKey> {
        let [env, optimizer, method, seed, depth, m] = self.0;
        let text = |i: usize| row.get(i).unwrap_or("").to_string();
        Ok(CellKey {
            env: text(env),
            optimizer: text(optimizer),
            method: text(method),
            seed: field(cols, row, line, seed)?,
            depth: field(cols, row, line, depth)?,
            train_tasks: field(cols, row, line, m)?,
        })
    }
}

fn records(
    path: &Path,
    reader: &mut csv::Reader<std::fs::File>,
) -> anyhow::Result<Vec<csv::StringRecord>> {
    reader
        .records()
        .enumerate()
        .map(|(i, r)| {
            r.with_context(|| format!("{} is malformed at row {}", path.display(), i + 1))
        })
        .collect()
}

/// The rows of a long CSV.
pub(crate) fn read_long(path: &Path) -> anyhow::Result<Vec<LongRow>> {
    let mut r = reader(path)?;
    let cols = Columns::of(path, &mut r)?;
    let cell = CellColumns::of(&cols)?;
    let (experiment, column, iteration, ret) = (
        cols.need("experiment")?,
        cols.need("column")?,
        cols.need("iteration")?,
        cols.need("return")?,
    );
    let k = cols.find("k");
    let mut out = Vec::new();
    for (i, row) in records(path, &mut r)?.iter().enumerate() {
        let line = i + 1;
        let ret: f64 = field(&cols, row, line, ret)?;
        anyhow::ensure!(
            ret.is_finite(),
            "{} row {line}: the return is not finite",
            cols.path
        );
        out.push(LongRow {
            experiment: row.get(experiment).unwrap_or("").to_string(),
            cell: cell.key(&cols, row, line)?,
            k: opt_field(&cols, row, line, k)?,
            column: row.get(column).unwrap_or("").to_string(),
            iteration: field(&cols, row, line, iteration)?,
            ret,
        });
    }
    Ok(out)
}

/// The rows of a per-task file.
pub(crate) fn read_tasks(path: &Path) -> anyhow::Result<Vec<TaskRow>> {
    let mut r = reader(path)?;
    let cols = Columns::of(path, &mut r)?;
    let cell = CellColumns::of(&cols)?;
    let [experiment, column, iteration, split, task, ret] = [
        cols.need("experiment")?,
        cols.need("column")?,
        cols.need("iteration")?,
        cols.need("split")?,
        cols.need("task")?,
        cols.need("return")?,
    ];
    let k = cols.find("k");
    // The task parameters follow the fixed columns.
    let first_param = super::super::per_task::PER_TASK_HEADER.len();
    let mut out = Vec::new();
    for (i, row) in records(path, &mut r)?.iter().enumerate() {
        let line = i + 1;
        let ret: f64 = field(&cols, row, line, ret)?;
        anyhow::ensure!(
            ret.is_finite(),
            "{} row {line}: the return is not finite",
            cols.path
        );
        let split_text = row.get(split).unwrap_or("").to_string();
        anyhow::ensure!(
            split_text == "train" || split_text == "test",
            "{} row {line}: split must be train or test, not `{split_text}`",
            cols.path
        );
        out.push(TaskRow {
            experiment: row.get(experiment).unwrap_or("").to_string(),
            cell: cell.key(&cols, row, line)?,
            k: opt_field(&cols, row, line, k)?,
            column: row.get(column).unwrap_or("").to_string(),
            iteration: field(&cols, row, line, iteration)?,
            split: split_text,
            task: field(&cols, row, line, task)?,
            params: row.iter().skip(first_param).collect::<Vec<_>>().join(","),
            ret,
        });
    }
    Ok(out)
}

/// Per seed, per iteration: a value (seed level) or the values per task.
pub(crate) type BySeed<T> = BTreeMap<u64, BTreeMap<u64, T>>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_of_one_prefix_are_one_source() {
        let p = |s: &str| label_of(Path::new(s));
        assert_eq!(p("d/swimmer-3seeds-q1.csv"), "d/swimmer-3seeds");
        assert_eq!(p("d/swimmer-3seeds-q3-sweeps.csv"), "d/swimmer-3seeds");
        assert_eq!(p("d/q2.csv"), "d");
        assert_eq!(
            p("d/halfcheetah-q4-warm-sigma0.csv"),
            "d/halfcheetah-q4-warm-sigma0"
        );
        // The folder and prefix the page finds the source's figures and tables by.
        let (_, dir, prefix) = source_of(Path::new("d/swimmer-3seeds-q3-depth.csv"));
        assert_eq!(
            (dir.as_path(), prefix.as_deref()),
            (Path::new("d"), Some("swimmer-3seeds"))
        );
        assert_eq!(source_of(Path::new("d/q1.csv")).2, None);
        assert_eq!(
            per_task_path(Path::new("d/x-q1.csv")),
            Path::new("d/x-q1_per_task.csv")
        );
    }

    #[test]
    fn a_malformed_csv_is_an_error_naming_the_file_and_row() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("q1.csv");
        std::fs::write(
            &f,
            "experiment,env,optimizer,method,seed,iteration,return,column,depth,train_tasks\n\
             q1,E,cmaes,maple-p,1,1,2.5,current_return,2,8\nq1,E,cmaes,maple-p,x,1,2.5,current_return,2,8\n",
        )
        .unwrap();
        let e = format!("{:#}", read_long(&f).unwrap_err());
        assert!(e.contains("q1.csv row 2") && e.contains("`seed`"), "{e}");
        std::fs::write(&f, "experiment,env\nq1,E\n").unwrap();
        let e = format!("{:#}", read_long(&f).unwrap_err());
        assert!(e.contains("lacks the column `optimizer`"), "{e}");
        let e = format!("{:#}", load(&[dir.path().join("nope")]).unwrap_err());
        assert!(e.contains("does not exist"), "{e}");
        let empty = dir.path().join("empty");
        std::fs::create_dir(&empty).unwrap();
        let e = format!("{:#}", load(&[empty]).unwrap_err());
        assert!(e.contains("holds no experiment CSV"), "{e}");
    }
}
