//! The result files of a run folder, written once training has finished:
//! the artifact, CSVs, figures (SVG and PNG) and `summary.json`.
//!
//! | file | what |
//! | --- | --- |
//! | `meta_policy.json` | the meta-policy artifact (`maple reuse` reads it) |
//! | `returns.csv` | iteration, env_steps, mean_train_return |
//! | `runs.csv` | every policy search's own history |
//! | `train_tasks.csv` | task, its parameters, group, train_return |
//! | `reward_matrix.csv` | task, prototype_0 … (methods with trails) |
//! | `learning_curve`, `learning_curve_steps` | the curve against iterations and env steps |
//! | `reward_matrix` | heat map of the reward vectors, rows sorted by group |
//! | `groups` | training tasks by group on their first two parameters |
//! | `summary.json` | [`Summary`] |
//! | `snapshots/iter-NNNN.json`, `snapshots/index.csv` | with `snapshot_every` = K: the meta-policy at iteration 0, K, 2K, …, T (same format as `meta_policy.json`), and iteration, env_steps, file of each |
//!
//! and what marks a folder as a maple run: [`inspect`] and [`start_fresh`]
//! (a run writes `config.json` first, so a folder holding a `config.json`
//! that reads as a maple run config is a maple run folder).

use crate::config::RunConfig;
use crate::csv_file::CsvFile;
use crate::plots::{Figure, HeatMap, Panel, Series};
use crate::plugins::PluginRecord;
use crate::run_lock::{LOCK_FILE, Refused, RunLock};
use crate::stats::mean;
use crate::text_file::write;
use anyhow::{Context, bail};
use maple_core::maple::{StageTimes, TrainOutcome};
use serde::Serialize;
use std::path::Path;

/// `summary.json`, also printed by `maple train --json`.
#[derive(Debug, Serialize)]
pub(crate) struct Summary<'a> {
    pub env: &'a str,
    pub method: String,
    pub optimizer: String,
    pub policy: String,
    pub seed: u64,
    /// m, the number of training tasks.
    pub train_tasks: usize,
    /// K, the number of groups.
    pub k: usize,
    pub groups: &'a [usize],
    pub ddcrp_mean_tables: Option<f64>,
    /// Deterministic return of the current solutions, mean over training tasks.
    pub mean_return_per_iteration: &'a [f64],
    /// The optimizers' own figure (best candidate so far; TRPO: batch mean).
    pub optimizer_return_per_iteration: &'a [f64],
    pub env_steps_per_iteration: &'a [u64],
    pub train_returns: &'a [f64],
    pub mean_train_return: f64,
    pub env_steps: u64,
    pub episodes: u64,
    pub evaluations: u64,
    /// Seconds.
    pub wall_time: f64,
    pub stage_times: &'a StageTimes,
    /// Env steps of each stage, beside `stage_times`.
    pub stage_env_steps: &'a maple_core::maple::StageSteps,
    /// The iteration of each point of the per-iteration lists, when they do
    /// not have one point per iteration (`score_every` > 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curve_iterations: Option<&'a [u64]>,
    /// The artifact's file name inside the run folder.
    pub artifact: &'static str,
}

/// The largest `summary.json` maple reads back (a paper-preset run's is
/// well under 1 MB; a larger file is not maple's).
pub(crate) const MAX_SUMMARY_BYTES: u64 = 1 << 28;

/// A run folder's `summary.json` text, read with the limit [`MAX_SUMMARY_BYTES`].
pub(crate) fn read_summary(path: &Path) -> anyhow::Result<String> {
    let bytes = maple_core::artifact::read_capped(path, MAX_SUMMARY_BYTES, "a summary.json")
        .with_context(|| format!("cannot read {}", path.display()))?;
    String::from_utf8(bytes).with_context(|| format!("{} is not UTF-8 text", path.display()))
}

/// What `--out` points at.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Found {
    /// Nothing there yet.
    Nothing,
    /// An empty folder (its lock file aside).
    Empty,
    /// A start of maple's that was killed before its marker was in place:
    /// the folder holds only the lock file and maple's temporary files of
    /// the marker (a run's `config.json` and `plugins.json`).
    HalfMade,
    /// A folder of this command's, by its marker.
    Ours,
    /// A folder of other files: the first one found, and why it is not this command's.
    Foreign { file: String, why: String },
}

/// A command that writes a folder, and the marker by which it knows its own
/// (lesson 10 of STYLE.md: every command that writes follows one folder rule).
#[derive(Debug)]
pub(crate) struct Owner {
    /// The command, as messages name it, and the value of its marker.
    pub command: &'static str,
    /// What its folders are called in messages (`a maple run folder`).
    pub what: &'static str,
    marker: Marker,
}

/// How a command's folder is marked.
#[derive(Debug)]
enum Marker {
    /// `maple train`'s: a `config.json` that reads as a maple run config
    /// (written first by every start).
    RunConfig,
    /// `maple experiment report`'s: its `claims.json` with this key, read
    /// up to `max_bytes` (the file is the report itself and grows with the
    /// claims: 94 KB for two envs of the campaign).
    JsonKey {
        file: &'static str,
        key: &'static str,
        max_bytes: u64,
    },
    /// [`MARKER_FILE`] naming the command, written before the command's
    /// first file. Folders written before the marker existed are
    /// recognised by `legacy`, when the command has a test for them.
    File {
        /// Other commands whose marker this one also accepts (their
        /// folders hold the same files: `maple finetune` writes into run
        /// folders).
        also_run_folders: bool,
        legacy: Option<fn(&Path) -> bool>,
    },
}

/// The marker file of the commands without a file of their own that marks
/// their folders: `{"maple_output": "<command>"}`.
pub(crate) const MARKER_FILE: &str = ".maple-output.json";
/// The key of [`MARKER_FILE`] holding the command.
const MARKER_KEY: &str = "maple_output";
/// The largest marker file maple reads (64 KiB).
const MAX_MARKER_BYTES: u64 = 1 << 16;

/// `maple train`: run folders.
pub(crate) const RUN: Owner = Owner {
    command: "maple train",
    what: "a maple run folder",
    marker: Marker::RunConfig,
};
/// `maple experiment q1|q2|q3|q4` (one folder serves every question: Q1,
/// Q3 and Q4 read back the cells Q2 trained).
pub(crate) const EXPERIMENT: Owner = Owner {
    command: "maple experiment",
    what: "a folder of maple experiment's",
    marker: Marker::File {
        also_run_folders: false,
        legacy: Some(holds_cells),
    },
};
/// `maple bench compare`.
pub(crate) const BENCH_COMPARE: Owner = Owner {
    command: "maple bench compare",
    what: "a folder of maple bench compare's",
    marker: Marker::File {
        also_run_folders: false,
        legacy: Some(holds_cells),
    },
};
/// `maple bench learning`.
pub(crate) const BENCH_LEARNING: Owner = Owner {
    command: "maple bench learning",
    what: "a folder of maple bench learning's",
    marker: Marker::File {
        also_run_folders: false,
        legacy: Some(holds_run_folders),
    },
};
/// `maple finetune --out DIR` (a run folder, where it writes by default, is one too).
pub(crate) const FINETUNE: Owner = Owner {
    command: "maple finetune",
    what: "a folder of maple finetune's or a run folder",
    marker: Marker::File {
        also_run_folders: true,
        legacy: None,
    },
};
/// The key of `claims.json` that marks a folder as `maple experiment report`'s.
pub(crate) const REPORT_KEY: &str = "maple_experiment_report";
/// `maple experiment report --out DIR`.
pub(crate) const REPORT: Owner = Owner {
    command: "maple experiment report",
    what: "an earlier report's folder",
    marker: Marker::JsonKey {
        file: "claims.json",
        key: REPORT_KEY,
        max_bytes: 1 << 26,
    },
};

/// A folder written before [`MARKER_FILE`] existed by a command of cells
/// (`runs/` holding a maple run folder).
fn holds_cells(dir: &Path) -> bool {
    holds_run_folders(&dir.join("runs"))
}

/// A folder with a maple run folder inside.
fn holds_run_folders(dir: &Path) -> bool {
    std::fs::read_dir(dir)
        .is_ok_and(|entries| entries.flatten().any(|e| is_run_folder(&e.path()).is_ok()))
}

/// `Ok` when `dir` holds a `config.json` that reads as a maple run config.
fn is_run_folder(dir: &Path) -> Result<(), String> {
    let config = dir.join("config.json");
    if !config.is_file() {
        return Err("it has no config.json".into());
    }
    RunConfig::load_json(&config)
        .map(drop)
        .map_err(|e| format!("its config.json is not a maple run config ({e:#})"))
}

/// The value of `key` in the JSON object `path`, if it reads as one (capped).
fn json_key(path: &Path, key: &str) -> Option<serde_json::Value> {
    json_key_capped(path, key, MAX_MARKER_BYTES).ok().flatten()
}

/// The value of `key` in the JSON object `path` of at most `max_bytes`;
/// `Err` names why the file cannot be read (too large, unreadable).
fn json_key_capped(
    path: &Path,
    key: &str,
    max_bytes: u64,
) -> Result<Option<serde_json::Value>, String> {
    let bytes = maple_core::artifact::read_capped(path, max_bytes, "a marker")
        .map_err(|e| e.to_string())?;
    let v: Option<serde_json::Value> = serde_json::from_slice(&bytes).ok();
    Ok(v.and_then(|v| v.get(key).cloned()))
}

impl Owner {
    /// `Ok` when the non-empty folder `dir` is this command's; else why not.
    fn owns(&self, dir: &Path) -> Result<(), String> {
        match &self.marker {
            Marker::RunConfig => is_run_folder(dir),
            Marker::JsonKey {
                file,
                key,
                max_bytes,
            } => {
                let path = dir.join(file);
                match json_key_capped(&path, key, *max_bytes) {
                    Ok(Some(_)) => Ok(()),
                    Err(e) if path.exists() => Err(format!("its {file} cannot be read ({e})")),
                    _ => Err(format!("it holds no {file} of {}", self.command)),
                }
            }
            Marker::File {
                also_run_folders,
                legacy,
            } => {
                let marker = dir.join(MARKER_FILE);
                match json_key(&marker, MARKER_KEY) {
                    Some(v) if v == self.command => Ok(()),
                    Some(v) => Err(format!(
                        "its {MARKER_FILE} says it is a folder of {}'s, not of {}'s",
                        v.as_str().unwrap_or("another command"),
                        self.command
                    )),
                    None if marker.exists() => Err(format!("its {MARKER_FILE} is not maple's")),
                    None if *also_run_folders && is_run_folder(dir).is_ok() => Ok(()),
                    None if legacy.is_some_and(|f| f(dir)) => Ok(()),
                    None => Err(format!("it has no {MARKER_FILE} of {}", self.command)),
                }
            }
        }
    }

    /// The temporary files of its marker a kill mid-write leaves behind
    /// ([`maple_core::artifact::write_atomic`]).
    fn leftovers(&self) -> &'static [&'static str] {
        match self.marker {
            Marker::RunConfig => START_LEFTOVERS,
            Marker::JsonKey { .. } => &[],
            Marker::File { .. } => &[".maple-output.json.tmp"],
        }
    }
}

/// The temporary files a start writes before renaming them into place
/// ([`maple_core::artifact::write_atomic`]): left behind by a kill mid-write.
const START_LEFTOVERS: &[&str] = &[".config.json.tmp", ".plugins.json.tmp"];

/// What `dir` is for `owner`: nothing, empty, maple's half-made start, its
/// own (by its marker), or something else (the first other file, and why).
pub(crate) fn inspect(dir: &Path, owner: &Owner) -> anyhow::Result<Found> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Found::Nothing),
        Err(e) if dir.exists() && !dir.is_dir() => {
            bail!("{} exists and is not a folder ({e})", dir.display())
        }
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", dir.display())),
    };
    let mut first = None;
    let mut leftovers = false;
    for entry in entries {
        let name = entry
            .with_context(|| format!("cannot read {}", dir.display()))?
            .file_name();
        if name == LOCK_FILE {
            continue;
        }
        if owner.leftovers().iter().any(|l| name == *l) {
            leftovers = true;
            continue;
        }
        first = Some(name.to_string_lossy().into_owned());
        break;
    }
    let Some(file) = first else {
        return Ok(if leftovers {
            Found::HalfMade
        } else {
            Found::Empty
        });
    };
    Ok(match owner.owns(dir) {
        Ok(()) => Found::Ours,
        Err(why) => Found::Foreign { file, why },
    })
}

/// The refusal of a folder of other files than `owner`'s.
fn foreign(dir: &Path, owner: &Owner, flag: &str, file: &str, why: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{} is not empty and is not {} ({why}; it holds {file}, among others): maple would \
         overwrite your files; choose a new or empty folder for {flag}",
        dir.display(),
        owner.what
    )
}

/// Refuse `dir` as `owner`'s output folder unless it is new, empty, maple's
/// half-made one or already `owner`'s; writes nothing. Call it before the
/// command's first write, then [`claim`] when it writes.
pub(crate) fn check_out(dir: &Path, owner: &Owner, flag: &str) -> anyhow::Result<Found> {
    let found = inspect(dir, owner)?;
    if let Found::Foreign { file, why } = &found {
        return Err(foreign(dir, owner, flag, file, why));
    }
    Ok(found)
}

/// [`check_out`], then make `dir` `owner`'s: create it and write its
/// marker when it is not yet marked (for the commands with a
/// [`MARKER_FILE`]). Every command that writes a folder but `maple train`
/// (whose `config.json` is its marker, see [`start_fresh`]) calls this
/// before its first file.
pub(crate) fn claim(dir: &Path, owner: &Owner, flag: &str) -> anyhow::Result<()> {
    let found = check_out(dir, owner, flag)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let marked = dir.join(MARKER_FILE).is_file();
    if matches!(owner.marker, Marker::File { .. }) && !(found == Found::Ours && marked) {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            MARKER_KEY: owner.command,
            "meaning": format!(
                "this folder is written by `{}`, which rewrites its own files here and refuses \
                 a folder without this marker that is not empty",
                owner.command
            ),
        }))?;
        write(&dir.join(MARKER_FILE), &text)?;
    }
    Ok(())
}

/// The message of the loser of two starts on one `--out`.
fn race(dir: &Path, pid: Option<u32>) -> anyhow::Error {
    anyhow::anyhow!(
        "{} was taken by {} at the same moment: two starts raced for one --out and the other won; \
         wait for it to end (then `maple train --resume {}` continues it if it was stopped), or \
         choose another --out",
        dir.display(),
        match pid {
            Some(pid) => format!("maple process {pid}"),
            None => "another maple process".to_string(),
        },
        dir.display()
    )
}

/// Refuse `dir` as the folder of a new run unless it is new, empty, maple's
/// half-made start, or a maple run that never reached a checkpoint (then it
/// starts again, as before).
fn check_fresh(dir: &Path) -> anyhow::Result<Found> {
    let found = check_out(dir, &RUN, "--out")?;
    let started = || dir.join("checkpoint.json").exists() || dir.join("summary.json").exists();
    match &found {
        Found::Ours if started() => {
            if let Some(pid) = crate::run_lock::held_by(dir) {
                bail!(
                    "{} already holds a run, which {} is writing now: wait until it ends, or \
                     choose another --out",
                    dir.display(),
                    crate::run_lock::holder(pid)
                );
            }
            bail!(
                "{} already holds a run: continue it with `maple train --resume {}` or choose another --out",
                dir.display(),
                dir.display()
            )
        }
        _ => {}
    }
    Ok(found)
}

/// Start a new run in `dir`, once every setting has been checked: refuse a
/// folder that is not new, empty, half-made or an unstarted maple run, and
/// write `config.json` and `plugins.json` under the folder's lock, which is
/// held until the returned value is dropped.
///
/// A new folder is built beside it (`.NAME.maple-start-PID`) and renamed
/// into place whole, so a kill leaves either no folder or a complete start;
/// a builder folder left by a kill is removed by the next start. An existing
/// folder is locked and checked again under the lock; a kill there while
/// `config.json` is written leaves a half-made start, which the next `--out`
/// starts again. The loser of two simultaneous starts is told of the race.
pub(crate) fn start_fresh(
    dir: &Path,
    cfg: &RunConfig,
    plugins: &PluginRecord,
) -> anyhow::Result<RunLock> {
    if check_fresh(dir)? == Found::Nothing {
        return start_new(dir, cfg, plugins);
    }
    let lock = match RunLock::try_acquire(dir) {
        Ok(l) => l,
        Err(Refused::Held(pid)) => return Err(race(dir, pid)),
        Err(Refused::Error(e)) => return Err(e),
    };
    let found = check_fresh(dir)?;
    if found == Found::HalfMade {
        eprintln!(
            "note: {} holds a start of maple's that was interrupted before its config.json was \
             written; starting it again",
            dir.display()
        );
    }
    for stale in START_LEFTOVERS.iter().chain(&["log.jsonl"]) {
        match std::fs::remove_file(dir.join(stale)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| {
                    format!("cannot remove the stale {stale} in {}", dir.display())
                });
            }
            _ => {}
        }
    }
    write_start(dir, cfg, plugins)?;
    Ok(lock)
}

/// `config.json` and `plugins.json` of a start.
fn write_start(dir: &Path, cfg: &RunConfig, plugins: &PluginRecord) -> anyhow::Result<()> {
    write(
        &dir.join("config.json"),
        &serde_json::to_string_pretty(cfg)?,
    )?;
    plugins.write(dir)
}

/// The builder folders of starts of `dir`: `.NAME.maple-start-*` beside it.
fn builder_prefix(dir: &Path) -> Option<String> {
    let name = dir.file_name()?.to_string_lossy();
    Some(format!(".{name}.maple-start-"))
}

/// Start a run in the new folder `dir`: build it beside, rename it in.
fn start_new(dir: &Path, cfg: &RunConfig, plugins: &PluginRecord) -> anyhow::Result<RunLock> {
    let (Some(parent), Some(prefix)) = (dir.parent(), builder_prefix(dir)) else {
        bail!("{} cannot be a run folder (it has no name)", dir.display());
    };
    let parent = if parent.as_os_str().is_empty() {
        Path::new(".")
    } else {
        parent
    };
    std::fs::create_dir_all(parent)
        .with_context(|| format!("cannot create {}", parent.display()))?;
    remove_stale_builders(parent, &prefix);
    let builder = parent.join(format!("{prefix}{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&builder);
    std::fs::create_dir(&builder)
        .with_context(|| format!("cannot create run folder {}", builder.display()))?;
    let built = RunLock::acquire(&builder).and_then(|lock| {
        write_start(&builder, cfg, plugins)?;
        Ok(lock)
    });
    let lock = match built {
        Ok(lock) => lock,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&builder);
            return Err(e);
        }
    };
    // rename(2) replaces an empty folder made meanwhile, never a full one.
    if let Err(e) = std::fs::rename(&builder, dir) {
        drop(lock);
        let _ = std::fs::remove_dir_all(&builder);
        if dir.exists() {
            return Err(race(dir, crate::run_lock::held_by(dir).flatten()));
        }
        return Err(e).with_context(|| {
            format!(
                "cannot move the new run folder {} to {}",
                builder.display(),
                dir.display()
            )
        });
    }
    Ok(lock.moved_to(dir))
}

/// Remove builder folders of `parent` named `prefix*` that no live process
/// holds and that hold nothing but a start's files (left by a kill).
fn remove_stale_builders(parent: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_string_lossy()
            .strip_prefix(prefix)
            .map(str::to_owned)
        else {
            continue;
        };
        // A live builder locks its folder just after creating it: skip it.
        if Path::new("/proc").join(&pid).exists() {
            continue;
        }
        let path = entry.path();
        let only_start_files = std::fs::read_dir(&path).is_ok_and(|files| {
            files.flatten().all(|f| {
                let n = f.file_name();
                n == LOCK_FILE
                    || n == "config.json"
                    || n == crate::plugins::PLUGINS_FILE
                    || START_LEFTOVERS.iter().any(|l| n == *l)
            })
        });
        if !only_start_files {
            continue;
        }
        if crate::run_lock::held_by(&path).is_none() {
            let _ = std::fs::remove_dir_all(&path);
        }
    }
}

/// Write every result file of `out` into `dir`; returns the summary.
pub(crate) fn write_run_folder<'a>(
    dir: &Path,
    cfg: &'a RunConfig,
    out: &'a TrainOutcome,
    wall: f64,
) -> anyhow::Result<Summary<'a>> {
    out.meta.save(&dir.join("meta_policy.json"))?;
    write_snapshots(dir, out)?;
    let names: Vec<&str> = out
        .meta
        .distribution
        .params
        .iter()
        .map(|p| p.name.as_str())
        .collect();
    returns_csv(out)?.write(&dir.join("returns.csv"))?;
    runs_csv(out)?.write(&dir.join("runs.csv"))?;
    train_tasks_csv(&names, out)?.write(&dir.join("train_tasks.csv"))?;

    let label = format!("{} / {} on {}", cfg.method, cfg.optimizer, cfg.env);
    let curve = &out.curve;
    if !curve.current_return.is_empty() {
        let iters = |ys: &[f64]| -> Vec<(f64, f64)> {
            ys.iter()
                .enumerate()
                .map(|(t, r)| {
                    (
                        curve.iterations.get(t).map_or(t as u64 + 1, |&i| i) as f64,
                        *r,
                    )
                })
                .collect()
        };
        let steps = |ys: &[f64]| -> Vec<(f64, f64)> {
            curve
                .env_steps
                .iter()
                .zip(ys)
                .map(|(s, r)| (*s as f64, *r))
                .collect()
        };
        for (stem, x_label, at) in [
            (
                "learning_curve",
                "iteration",
                &iters as &dyn Fn(&[f64]) -> Vec<(f64, f64)>,
            ),
            ("learning_curve_steps", "env steps (whole run)", &steps),
        ] {
            Figure::new(label.as_str())
                .with_panel(
                    Panel::new("", x_label, "mean return over training tasks")
                        .with_series(Series::line(
                            "current solution (deterministic, fresh seeds)",
                            at(&curve.current_return),
                        ))
                        .with_series(Series::line(
                            "optimizer's own figure",
                            at(&curve.optimizer_return),
                        )),
                )
                .save(&dir.join(stem))?;
        }
    }
    if let Some(rm) = &out.reward_matrix {
        let mut header = vec!["task".to_string()];
        header.extend((0..rm.returns.len()).map(|j| format!("prototype_{j}")));
        let mut csv = CsvFile::new(header)?;
        for (i, row) in rm.returns.iter().enumerate() {
            csv.row(std::iter::once(i.to_string()).chain(row.iter().map(f64::to_string)))?;
        }
        csv.write(&dir.join("reward_matrix.csv"))?;
        // Rows sorted by group so that blocks are visible.
        let mut order: Vec<usize> = (0..rm.returns.len()).collect();
        order.sort_by_key(|&i| (out.meta.groups().get(i).copied().unwrap_or(0), i));
        let vectors = rm.reward_vectors();
        HeatMap {
            title: format!(
                "normalised reward vectors (K = {}), sorted by group",
                out.meta.k()
            ),
            row_label: "task i".into(),
            col_label: "prototype j".into(),
            values: order
                .iter()
                .map(|&i| order.iter().map(|&j| vectors[i][j]).collect())
                .collect(),
        }
        .save(&dir.join("reward_matrix"))?;
    }
    if !out.meta.groups().is_empty() && !names.is_empty() {
        let mut panel = Panel::new("", names[0], names.get(1).copied().unwrap_or("-"));
        for g in 0..=out.meta.groups().iter().copied().max().unwrap_or(0) {
            let points = out
                .meta
                .train_tasks
                .iter()
                .zip(out.meta.groups())
                .filter(|(_, group)| **group == g)
                .map(|(t, _)| (t[0], t.get(1).copied().unwrap_or(0.0)))
                .collect();
            panel = panel.with_series(Series::markers(format!("group {g}"), points));
        }
        Figure::new("training tasks by group")
            .with_panel(panel)
            .save(&dir.join("groups"))?;
    }

    let summary = Summary {
        env: &cfg.env,
        method: cfg.method.to_string(),
        optimizer: cfg.optimizer.to_string(),
        policy: cfg.policy.to_string(),
        seed: cfg.seed,
        train_tasks: out.meta.train_tasks.len(),
        k: out.meta.k(),
        groups: out.meta.groups(),
        ddcrp_mean_tables: out.ddcrp_mean_tables,
        mean_return_per_iteration: &out.curve.current_return,
        optimizer_return_per_iteration: &out.curve.optimizer_return,
        env_steps_per_iteration: &out.curve.env_steps,
        train_returns: &out.train_returns,
        mean_train_return: mean(&out.train_returns),
        env_steps: out.counts.env_steps,
        episodes: out.counts.episodes,
        evaluations: out.counts.evaluations,
        wall_time: wall,
        stage_times: &out.stage_times,
        stage_env_steps: &out.stage_env_steps,
        curve_iterations: {
            let its = &out.curve.iterations;
            let every = its.iter().enumerate().all(|(t, &i)| i == t as u64 + 1);
            (!every).then_some(its.as_slice())
        },
        artifact: "meta_policy.json",
    };
    write(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    Ok(summary)
}

/// The curve of the mean training return per iteration: `current_return` is
/// the deterministic return of each search's current solution (CMA-ES mean,
/// RACOS best, TRPO mean action) on fresh seeds, `optimizer_return` the
/// optimizers' own figure (best candidate so far; TRPO: batch mean), and
/// `env_steps` every step of the run so far (prototypes and reward matrix included).
fn returns_csv(out: &TrainOutcome) -> anyhow::Result<CsvFile> {
    let c = &out.curve;
    let mut csv = CsvFile::new([
        "iteration",
        "env_steps",
        "current_return",
        "optimizer_return",
    ])?;
    for t in 0..c.current_return.len() {
        csv.row([
            c.iterations.get(t).map_or(t as u64 + 1, |&i| i).to_string(),
            c.env_steps[t].to_string(),
            c.current_return[t].to_string(),
            c.optimizer_return[t].to_string(),
        ])?;
    }
    Ok(csv)
}

/// Every policy search's own history, by run label.
fn runs_csv(out: &TrainOutcome) -> anyhow::Result<CsvFile> {
    let mut csv = CsvFile::new([
        "run",
        "iteration",
        "evaluations",
        "episodes",
        "env_steps",
        "current_return",
        "optimizer_return",
        "mean_return",
        "wall_time",
    ])?;
    for (label, run) in &out.searches {
        for h in &run.history {
            csv.row([
                label.clone(),
                h.iteration.to_string(),
                h.evaluations.to_string(),
                h.episodes.to_string(),
                h.env_steps.to_string(),
                h.current_cost.map_or(String::new(), |c| (-c).to_string()),
                (-h.best_cost).to_string(),
                (-h.mean_cost).to_string(),
                format!("{:.3}", h.wall_time),
            ])?;
        }
    }
    Ok(csv)
}

/// Training tasks: index, parameters (one column each, named by the plugin),
/// group (empty without groups) and final return.
fn train_tasks_csv(names: &[&str], out: &TrainOutcome) -> anyhow::Result<CsvFile> {
    let header = std::iter::once("task")
        .chain(names.iter().copied())
        .chain(["group", "train_return"]);
    let mut csv = CsvFile::new(header)?;
    for (i, tau) in out.meta.train_tasks.iter().enumerate() {
        let group = out
            .meta
            .groups()
            .get(i)
            .map_or(String::new(), |g| g.to_string());
        let row = std::iter::once(i.to_string())
            .chain(tau.iter().map(f64::to_string))
            .chain([group, out.train_returns[i].to_string()]);
        csv.row(row)?;
    }
    Ok(csv)
}

/// The snapshot file of iteration `t` inside a run folder.
pub(crate) fn snapshot_path(dir: &Path, t: u64) -> std::path::PathBuf {
    dir.join("snapshots").join(format!("iter-{t:04}.json"))
}

/// `snapshots/`: one meta-policy file per snapshot iteration and an index
/// (nothing when the run took no snapshots).
fn write_snapshots(dir: &Path, out: &TrainOutcome) -> anyhow::Result<()> {
    if out.snapshots.is_empty() {
        return Ok(());
    }
    let sub = dir.join("snapshots");
    std::fs::create_dir_all(&sub)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", sub.display()))?;
    let mut index = CsvFile::new(["iteration", "env_steps", "file"])?;
    for s in &out.snapshots {
        let path = snapshot_path(dir, s.iteration);
        s.meta.save(&path)?;
        index.row([
            s.iteration.to_string(),
            s.env_steps.to_string(),
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        ])?;
    }
    index.write(&sub.join("index.csv"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use maple_core::env::TaskParamSpec;
    use maple_core::maple::MetaPolicy;
    use maple_core::maple::RewardMatrix;
    use maple_core::search::Counts;
    use maple_core::task::TaskDistribution;

    /// An outcome of two groups over two plugin-named parameters, without policies.
    fn outcome(names: [&str; 2]) -> TrainOutcome {
        let params = names
            .iter()
            .map(|n| TaskParamSpec {
                name: n.to_string(),
                low: 0.0,
                high: 1.0,
                default_value: 0.5,
            })
            .collect();
        TrainOutcome {
            meta: MetaPolicy {
                method: maple_core::maple::Method::MapleP,
                env_id: "Toy-v0".into(),
                config: serde_json::Value::Null,
                distribution: TaskDistribution::from_params(params).unwrap(),
                train_tasks: vec![vec![0.25, 0.5], vec![0.75, 0.125], vec![0.5, 1.0]],
                grouping: Some(maple_core::maple::Grouping {
                    k: 2,
                    groups: vec![0, 1, 0],
                    ddcrp_mean_tables: Some(2.5),
                }),
                classifier: maple_core::maple::GroupClassifier::One,
                policies: Vec::new(),
                prototypes: Vec::new(),
                eval_episodes: 1,
            },
            reward_matrix: Some(RewardMatrix {
                returns: vec![vec![1.0, -2.0, 0.5]; 3],
                env_steps: 9,
            }),
            ddcrp_mean_tables: Some(2.5),
            curve: maple_core::maple::TrainingCurve {
                current_return: vec![-3.0, -1.5],
                optimizer_return: vec![-2.0, -1.0],
                env_steps: vec![100, 200],
                iterations: vec![1, 2],
            },
            train_returns: vec![-1.0, -2.0, -0.5],
            counts: Counts {
                evaluations: 4,
                episodes: 8,
                env_steps: 200,
            },
            stage_times: StageTimes::default(),
            stage_env_steps: Default::default(),
            searches: Default::default(),
            snapshots: Vec::new(),
        }
    }

    /// Issue 23, item 2: the one folder rule with each command's marker.
    #[test]
    fn issue_23_a_folder_is_taken_only_by_its_own_command() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        assert_eq!(inspect(&dir, &EXPERIMENT).unwrap(), Found::Nothing);
        claim(&dir, &EXPERIMENT, "--out").unwrap();
        assert_eq!(inspect(&dir, &EXPERIMENT).unwrap(), Found::Ours);
        std::fs::write(dir.join("q1.csv"), "ours\n").unwrap();
        claim(&dir, &EXPERIMENT, "--out").unwrap();
        let e = check_out(&dir, &BENCH_LEARNING, "--out").unwrap_err();
        let e = format!("{e:#}");
        assert!(
            e.contains("maple experiment's, not of maple bench learning's") && e.contains("--out"),
            "{e}"
        );
        // A user's file alone, and a kill while the marker was written.
        let mine = tmp.path().join("mine");
        std::fs::create_dir(&mine).unwrap();
        std::fs::write(mine.join("q1.csv"), "mine\n").unwrap();
        let e = format!("{:#}", claim(&mine, &EXPERIMENT, "--out").unwrap_err());
        assert!(e.contains("q1.csv") && e.contains("mine"), "{e}");
        assert!(!mine.join(MARKER_FILE).exists());
        let half = tmp.path().join("half");
        std::fs::create_dir(&half).unwrap();
        std::fs::write(half.join(".maple-output.json.tmp"), "{").unwrap();
        assert_eq!(inspect(&half, &EXPERIMENT).unwrap(), Found::HalfMade);
        claim(&half, &EXPERIMENT, "--out").unwrap();
        assert_eq!(inspect(&half, &EXPERIMENT).unwrap(), Found::Ours);
        // A folder of cells from before the marker is still the experiment's.
        let old = tmp.path().join("old");
        let cell = old.join("runs").join("maple-p-cmaes-N2-m10-s1");
        std::fs::create_dir_all(&cell).unwrap();
        std::fs::write(
            cell.join("config.json"),
            serde_json::to_string(&RunConfig::default()).unwrap(),
        )
        .unwrap();
        assert_eq!(inspect(&old, &EXPERIMENT).unwrap(), Found::Ours);
        assert_eq!(inspect(&old, &BENCH_COMPARE).unwrap(), Found::Ours);
        assert!(matches!(
            inspect(&old, &BENCH_LEARNING).unwrap(),
            Found::Foreign { .. }
        ));
        // finetune takes a run folder, where it writes by default.
        assert_eq!(inspect(&cell, &FINETUNE).unwrap(), Found::Ours);
    }

    #[test]
    fn a_parameter_name_with_a_comma_and_a_quote_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let name = r#"leg "front, left" length"#;
        let out = outcome([name, "mass"]);
        write_run_folder(dir.path(), &RunConfig::default(), &out, 1.0).unwrap();
        let mut reader = csv::Reader::from_path(dir.path().join("train_tasks.csv")).unwrap();
        assert_eq!(
            reader.headers().unwrap(),
            vec!["task", name, "mass", "group", "train_return"]
        );
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(rows[1], vec!["1", "0.75", "0.125", "1", "-2"]);
        assert_eq!(rows.len(), 3);
    }

    #[test]
    fn the_run_folder_holds_every_file_with_its_columns() {
        let dir = tempfile::tempdir().unwrap();
        let out = outcome(["x", "y"]);
        let cfg = RunConfig::default();
        let summary = write_run_folder(dir.path(), &cfg, &out, 1.0).unwrap();
        for stem in [
            "learning_curve",
            "learning_curve_steps",
            "reward_matrix",
            "groups",
        ] {
            for ext in ["svg", "png"] {
                let f = dir.path().join(format!("{stem}.{ext}"));
                assert!(f.is_file(), "{} missing", f.display());
            }
        }
        let returns = std::fs::read_to_string(dir.path().join("returns.csv")).unwrap();
        assert_eq!(
            returns,
            "iteration,env_steps,current_return,optimizer_return\n1,100,-3,-2\n2,200,-1.5,-1\n"
        );
        let rm = std::fs::read_to_string(dir.path().join("reward_matrix.csv")).unwrap();
        assert_eq!(
            rm.lines().next(),
            Some("task,prototype_0,prototype_1,prototype_2")
        );
        assert_eq!(rm.lines().nth(1), Some("0,1,-2,0.5"));
        // summary.json: the keys and values `maple train --json` has always printed.
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(json, serde_json::to_value(&summary).unwrap());
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        assert_eq!(
            keys,
            [
                "artifact",
                "ddcrp_mean_tables",
                "env",
                "env_steps",
                "env_steps_per_iteration",
                "episodes",
                "evaluations",
                "groups",
                "k",
                "mean_return_per_iteration",
                "mean_train_return",
                "method",
                "optimizer",
                "optimizer_return_per_iteration",
                "policy",
                "seed",
                "stage_env_steps",
                "stage_times",
                "train_returns",
                "train_tasks",
                "wall_time",
            ]
        );
        assert_eq!(json["mean_train_return"], serde_json::json!(-7.0 / 6.0));
        assert_eq!(json["groups"], serde_json::json!([0, 1, 0]));
        assert_eq!(json["train_tasks"], 3);
        // Two groups in the scatter's legend.
        let svg = std::fs::read_to_string(dir.path().join("groups.svg")).unwrap();
        let legend = |g: &str| svg.contains(&format!("\n{g}\n</text>"));
        assert!(legend("group 0") && legend("group 1") && !legend("group 2"));
    }

    /// A report's own `claims.json` marks its folder however many claims it
    /// holds: the campaign's grew past the 64 KiB of other markers and the
    /// next report refused the folder, saying it held no claims.json.
    #[test]
    fn a_large_report_folder_is_still_the_reports() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<String> = (0..10_000).map(|i| format!("row {i}")).collect();
        let text = serde_json::json!({ REPORT_KEY: 1, "rows": rows }).to_string();
        assert!(text.len() as u64 > MAX_MARKER_BYTES);
        std::fs::write(dir.path().join("claims.json"), &text).unwrap();
        assert_eq!(REPORT.owns(dir.path()), Ok(()));
        // A claims.json that is not the report's, and one too large, are named.
        std::fs::write(dir.path().join("claims.json"), "{\"rows\": []}").unwrap();
        let err = REPORT.owns(dir.path()).unwrap_err();
        assert!(err.contains("holds no claims.json"), "{err}");
        let f = std::fs::File::create(dir.path().join("claims.json")).unwrap();
        f.set_len((1 << 26) + 1).unwrap();
        let err = REPORT.owns(dir.path()).unwrap_err();
        assert!(err.contains("cannot be read"), "{err}");
    }
}
