//! `maple bench compare` and `maple experiment q1|q3` on the toy PointGoal
//! task: each writes its files with the documented columns, scores every cell
//! on the same unseen test tasks, reads finished cells back on a rerun (same
//! bytes), and resumes after `kill -9` to the uninterrupted result.

use maple_tests::{maple, run, temp_dir};
use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};

const LONG_HEADER: &str = "experiment,env,optimizer,method,seed,iteration,env_steps,wall_s,return,column,meaning,depth,train_tasks,k";

const PER_TASK_HEADER: &str = "experiment,env,optimizer,method,seed,depth,train_tasks,k,column,iteration,split,task,group,return";

/// A config making TRPO cheap enough for a test, and checkpoints frequent.
fn config(dir: &Path) -> String {
    let path = dir.join("c.toml");
    std::fs::write(
        &path,
        "checkpoint_secs = 0.0\n[trpo]\nsteps_per_iteration = 200\nn_critic_updates = 1\n",
    )
    .unwrap();
    path.to_str().unwrap().to_string()
}

fn maple_ok(args: &[&str]) -> (String, String) {
    let (out, stdout, stderr) = run(maple(args));
    assert!(out.status.success(), "maple {args:?} failed: {stderr}");
    (stdout, stderr)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn csv_rows(p: &Path) -> Vec<Vec<String>> {
    // The files are written by the csv crate; fields with commas are quoted.
    let text = read(p);
    let mut rows = Vec::new();
    for line in text.lines() {
        let mut fields = Vec::new();
        let (mut cur, mut quoted) = (String::new(), false);
        for ch in line.chars() {
            match ch {
                '"' => quoted = !quoted,
                ',' if !quoted => fields.push(std::mem::take(&mut cur)),
                c => cur.push(c),
            }
        }
        fields.push(cur);
        rows.push(fields);
    }
    rows
}

/// Every top-level file of an experiment folder, by name (bytes).
fn top_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && !p.ends_with("c.toml"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// The test tasks of every scored cell under `dir/runs`, with the cell's name.
fn scored_tasks(dir: &Path) -> Vec<(String, Value)> {
    let mut out: Vec<(String, Value)> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("test_score.json").is_file())
        .map(|p| {
            let s: Value = serde_json::from_str(&read(&p.join("test_score.json"))).unwrap();
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                s["test"]["tasks"].clone(),
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn bench_compare_writes_its_files_scores_every_cell_on_the_same_tasks_and_reruns_as_a_no_op() {
    let tmp = temp_dir();
    let out = tmp.path().join("cmp");
    let cfg = config(tmp.path());
    let args = [
        "bench",
        "compare",
        "--env",
        "PointGoal-v0",
        "--methods",
        "maple-r,lstm,single",
        "--optimizers",
        "cmaes,trpo",
        "--seeds",
        "1,2",
        "--env-steps",
        "600",
        "--test-tasks",
        "3",
        "--train-tasks",
        "3",
        "--iterations",
        "3",
        "--config",
        &cfg,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let (stdout, stderr) = maple_ok(&args);
    let table: Value = serde_json::from_str(&stdout).expect("--json prints the table");
    assert!(stderr.contains("[1/12]"), "progress on stderr: {stderr}");

    // The table: one row per method × optimizer, lstm with trpo included (BPTT).
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    let row = |m: &str, o: &str| {
        rows.iter()
            .find(|r| r["method"] == m && r["optimizer"] == o)
            .unwrap_or_else(|| panic!("no row {m}/{o}"))
    };
    for (m, o) in [
        ("maple-r", "cmaes"),
        ("lstm", "cmaes"),
        ("lstm", "trpo"),
        ("single", "trpo"),
    ] {
        let r = row(m, o);
        assert_eq!(r["seeds"], 2, "{r}");
        assert_eq!(r["note"], "");
        for k in ["train_return_mean", "test_return_mean", "env_steps_mean"] {
            assert!(
                r[k].as_f64().is_some_and(f64::is_finite),
                "{m}/{o} {k}: {r}"
            );
        }
    }
    for f in [
        "compare.csv",
        "compare_table.csv",
        "compare_table.json",
        "compare_table.md",
        "test_tasks.csv",
        "compare_test_return.svg",
        "compare_test_return.png",
        "compare_train_curve.svg",
        "compare_train_curve.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(read(&out.join("compare_table.md")).contains("± "));

    // The long CSV: its columns, and curve, train and test rows of every cell that ran.
    let long = csv_rows(&out.join("compare.csv"));
    assert_eq!(long[0].join(","), LONG_HEADER);
    let col = |name: &str| long[0].iter().position(|c| c == name).unwrap();
    let (method, opt, seed, column, ret) = (
        col("method"),
        col("optimizer"),
        col("seed"),
        col("column"),
        col("return"),
    );
    for o in ["cmaes", "trpo"] {
        for m in ["maple-r", "lstm", "single"] {
            for s in ["1", "2"] {
                let mine: Vec<&Vec<String>> = long[1..]
                    .iter()
                    .filter(|r| r[opt] == o && r[method] == m && r[seed] == s)
                    .collect();
                let count = |c: &str| mine.iter().filter(|r| r[column] == c).count();
                assert!(count("current_return") >= 1, "{m}/{o}/{s}");
                assert_eq!(count("train_return"), 1, "{m}/{o}/{s}");
                assert_eq!(count("test_return"), 1, "{m}/{o}/{s}");
                for r in &mine {
                    assert!(r[ret].parse::<f64>().unwrap().is_finite());
                    assert_eq!(r[col("experiment")], "compare");
                }
            }
        }
    }

    // Every cell that ran was scored on the tasks of test_tasks.csv.
    let tasks = csv_rows(&out.join("test_tasks.csv"));
    assert_eq!(tasks[0], ["task", "goal_angle"]);
    let expected: Vec<Vec<f64>> = tasks[1..]
        .iter()
        .map(|r| r[1..].iter().map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(expected.len(), 3);
    let scored = scored_tasks(&out);
    assert_eq!(scored.len(), 12, "12 cells, none refused: {scored:?}");
    for (name, t) in &scored {
        assert_eq!(*t, serde_json::json!(expected), "{name}");
    }
    // Distinct seeds are distinct runs, the same tasks give one test return per cell.
    let cell = |n: &str| -> Value {
        serde_json::from_str(&read(&out.join("runs").join(n).join("test_score.json"))).unwrap()
    };
    assert_ne!(
        cell("maple-r-cmaes-N2-m3-s1")["returns"],
        cell("maple-r-cmaes-N2-m3-s2")["returns"]
    );

    // A rerun reads every cell back and writes the same bytes.
    let before = top_files(&out);
    let (stdout2, stderr2) = maple_ok(&args);
    assert_eq!(stdout2, stdout);
    assert_eq!(stderr2.matches("finished earlier").count(), 12, "{stderr2}");
    assert!(!stderr2.contains(": training"), "{stderr2}");
    assert_eq!(top_files(&out), before);

    // Other settings into the same folder are refused before anything is written.
    let mut other = args.to_vec();
    let i = other.iter().position(|a| *a == "600").unwrap();
    other[i] = "700";
    let (o, _, e) = run(maple(&other));
    assert!(!o.status.success());
    assert!(e.contains("other settings"), "{e}");
    assert_eq!(top_files(&out), before);
}

/// The result of an experiment folder without wall times (which differ between sessions).
fn without_wall(dir: &Path, long: &str, table: &str) -> (Vec<Vec<String>>, Value) {
    let mut rows = csv_rows(&dir.join(long));
    let w = rows[0].iter().position(|c| c == "wall_s").unwrap();
    for r in &mut rows[1..] {
        r[w].clear();
    }
    let mut t: Value = serde_json::from_str(&read(&dir.join(table))).unwrap();
    for r in t["rows"].as_array_mut().unwrap() {
        r["wall_s_mean"] = Value::Null;
    }
    (rows, t)
}

#[test]
fn bench_compare_killed_mid_cell_resumes_to_the_uninterrupted_result() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    let args = |out: &Path| -> Vec<String> {
        [
            "bench",
            "compare",
            "--env",
            "PointGoal-v0",
            "--methods",
            "maple-r",
            "--optimizers",
            "racos",
            "--seeds",
            "1,2",
            "--env-steps",
            "1000000",
            "--test-tasks",
            "3",
            "--train-tasks",
            "4",
            // Long enough to be killed inside the second cell.
            "--iterations",
            "300",
            "--config",
            &cfg,
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let whole = tmp.path().join("whole");
    maple_ok(&strs(&args(&whole)));

    let cut = tmp.path().join("cut");
    let a = args(&cut);
    let mut child = maple(&strs(&a))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let second = cut.join("runs/maple-r-racos-N2-m4-s2");
    let start = Instant::now();
    loop {
        let log = std::fs::read_to_string(second.join("log.jsonl")).unwrap_or_default();
        if log.contains("\"run\":\"group-0\"") && log.lines().count() > 30 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the second cell never reached group training"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("the command finished before it could be killed; make it longer");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL: no chance to clean up
    child.wait().unwrap();
    assert!(
        cut.join("runs/maple-r-racos-N2-m4-s1/summary.json")
            .is_file()
    );
    assert!(
        !second.join("summary.json").exists(),
        "killed inside the second cell"
    );
    assert!(!cut.join("compare.csv").exists());

    let (_, stderr) = maple_ok(&strs(&a));
    assert!(stderr.contains("s1: finished earlier"), "{stderr}");
    assert!(
        stderr.contains("s2: resuming from its checkpoint"),
        "{stderr}"
    );
    assert_eq!(
        without_wall(&whole, "compare.csv", "compare_table.json"),
        without_wall(&cut, "compare.csv", "compare_table.json")
    );
    assert_eq!(scored_tasks(&whole), scored_tasks(&cut));
    for s in ["s1", "s2"] {
        let score =
            |d: &Path| read(&d.join(format!("runs/maple-r-racos-N2-m4-{s}/test_score.json")));
        assert_eq!(score(&whole), score(&cut), "{s}");
    }
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

#[test]
fn experiment_q1_writes_curves_of_its_four_methods_and_reruns_as_a_no_op() {
    let tmp = temp_dir();
    let out = tmp.path().join("q1");
    let cfg = config(tmp.path());
    let args = [
        "experiment",
        "q1",
        "--env",
        "PointGoal-v0",
        "--optimizers",
        "racos,trpo",
        "--seeds",
        "1,2",
        "--train-tasks",
        "3",
        "--iterations",
        "3",
        "--config",
        &cfg,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    let (stdout, _) = maple_ok(&args);
    let table: Value = serde_json::from_str(&stdout).unwrap();
    let rows = table["rows"].as_array().unwrap();
    let methods: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    assert_eq!(
        methods,
        [
            "maple-p", "maple-r", "lstm", "single", "maple-p", "maple-r", "lstm", "single"
        ]
    );
    for f in [
        "q1.csv",
        "q1_table.csv",
        "q1_table.json",
        "q1_table.md",
        "q1_iterations.svg",
        "q1_iterations.png",
        "q1_env_steps.svg",
        "q1_env_steps.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let long = csv_rows(&out.join("q1.csv"));
    assert_eq!(long[0].join(","), LONG_HEADER);
    let col = |name: &str| long[0].iter().position(|c| c == name).unwrap();
    // Curve rows carry each run's returns.csv current_return, in order.
    let run = out.join("runs/maple-r-racos-N2-m3-s2");
    let returns = csv_rows(&run.join("returns.csv"));
    let curve: Vec<(String, String, String)> = long[1..]
        .iter()
        .filter(|r| {
            r[col("method")] == "maple-r"
                && r[col("optimizer")] == "racos"
                && r[col("seed")] == "2"
                && r[col("column")] == "current_return"
        })
        .map(|r| {
            (
                r[col("iteration")].clone(),
                r[col("env_steps")].clone(),
                r[col("return")].clone(),
            )
        })
        .collect();
    let ci = |n: &str| returns[0].iter().position(|c| c == n).unwrap();
    let expected: Vec<(String, String, String)> = returns[1..]
        .iter()
        .map(|r| {
            (
                r[ci("iteration")].clone(),
                r[ci("env_steps")].clone(),
                r[ci("current_return")].clone(),
            )
        })
        .collect();
    assert_eq!(curve, expected);
    assert_eq!(curve.len(), 3);
    // No test tasks in Q1.
    assert!(long[1..].iter().all(|r| r[col("column")] != "test_return"));
    // The figures: one panel per optimizer, titled by it.
    let svg = read(&out.join("q1_env_steps.svg"));
    assert!(svg.contains("racos") && svg.contains("trpo"));

    let before = top_files(&out);
    let (stdout2, _) = maple_ok(&args);
    assert_eq!(stdout2, stdout);
    assert_eq!(top_files(&out), before);
}

#[test]
fn experiment_q3_sweeps_share_test_tasks_and_a_killed_run_resumes_to_the_same_result() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    let args = |out: &Path, iterations: &str, sweeps: &str, depths: &str| -> Vec<String> {
        [
            "experiment",
            "q3",
            "--sweeps",
            sweeps,
            "--env",
            "PointGoal-v0",
            "--optimizers",
            "racos",
            "--seeds",
            "1",
            "--depths",
            depths,
            "--task-counts",
            "2,4",
            "--train-tasks",
            "4",
            "--test-tasks",
            "3",
            "--iterations",
            iterations,
            "--config",
            &cfg,
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    // Small: every file, every sweep, the same tasks everywhere, a no-op rerun.
    let small = tmp.path().join("small");
    maple_ok(&strs(&args(&small, "3", "depth,grouping,tasks", "1,2")));
    for f in [
        "q3.csv",
        "q3_table.csv",
        "q3_table.json",
        "q3_table.md",
        "test_tasks.csv",
        "q3_depth.svg",
        "q3_depth.png",
        "q3_grouping.svg",
        "q3_grouping.png",
        "q3_tasks.svg",
        "q3_tasks.png",
    ] {
        assert!(small.join(f).is_file(), "{f} missing");
    }
    // The sweep figures: a train and a test panel per optimizer, a line per
    // method named as the method (so drawn in its fixed colour).
    for f in ["q3_depth.svg", "q3_tasks.svg"] {
        let svg = std::fs::read_to_string(small.join(f)).unwrap();
        for text in ["racos: train", "racos: test", "maple-p", "maple-r"] {
            assert!(svg.lines().any(|l| l.trim() == text), "{f} lacks {text}");
        }
        // The LSTM is in the task sweep (the paper's "more tasks help MAPLE
        // and the LSTM"), not in the depth sweep (it has no trails).
        let lstm = svg.lines().any(|l| l.trim() == "lstm");
        assert_eq!(lstm, f == "q3_tasks.svg", "{f}: the LSTM's line");
        assert!(
            !svg.contains("maple-p test"),
            "{f}: a series per method and value"
        );
    }
    let long = csv_rows(&small.join("q3.csv"));
    assert_eq!(long[0].join(","), LONG_HEADER);
    let col = |name: &str| long[0].iter().position(|c| c == name).unwrap();
    let count = |exp: &str, column: &str| {
        long[1..]
            .iter()
            .filter(|r| r[col("experiment")] == exp && r[col("column")] == column)
            .count()
    };
    // depth: 2 N × maple-p/r; grouping: 4 methods; tasks: 2 m × maple-p/r and the LSTM.
    for (exp, n) in [("q3-depth", 4), ("q3-grouping", 4), ("q3-tasks", 6)] {
        assert_eq!(count(exp, "train_return"), n, "{exp}");
        assert_eq!(count(exp, "test_return"), n, "{exp}");
    }
    let sweep_values = |exp: &str, c: &str| {
        let mut v: Vec<String> = long[1..]
            .iter()
            .filter(|r| r[col("experiment")] == exp)
            .map(|r| r[col(c)].clone())
            .collect();
        v.dedup();
        v.sort();
        v.dedup();
        v
    };
    assert_eq!(sweep_values("q3-depth", "depth"), ["1", "2"]);
    assert_eq!(sweep_values("q3-tasks", "train_tasks"), ["2", "4"]);
    // Shared cells ran once: N=2, m=4 maple-p/r serve all three sweeps;
    // the LSTM at m = 2 and 4.
    assert_eq!(
        std::fs::read_dir(small.join("runs")).unwrap().count(),
        2 + 2 + 2 + 1 + 1 + 2
    );
    let scored = scored_tasks(&small);
    assert_eq!(scored.len(), 10);
    assert!(scored.iter().all(|(_, t)| *t == scored[0].1), "{scored:?}");
    assert_eq!(scored[0].1.as_array().unwrap().len(), 3);
    // The per-task file: every cell's training tasks (with groups) and test
    // tasks, with the task parameter; K in both files.
    let per = csv_rows(&small.join("q3_per_task.csv"));
    assert_eq!(
        per[0].join(","),
        format!("{PER_TASK_HEADER},goal_angle"),
        "the fixed columns, then the env's parameters"
    );
    let pc = |name: &str| per[0].iter().position(|c| c == name).unwrap();
    let per_count = |exp: &str, split: &str| {
        per[1..]
            .iter()
            .filter(|r| r[pc("experiment")] == exp && r[pc("split")] == split)
            .count()
    };
    // depth: 4 cells at m = 4; grouping: 4 at m = 4; tasks: m = 2 and 4, 3 cells each.
    for (exp, train, cells) in [
        ("q3-depth", 16, 4),
        ("q3-grouping", 16, 4),
        ("q3-tasks", 18, 6),
    ] {
        assert_eq!(per_count(exp, "train"), train, "{exp}");
        assert_eq!(per_count(exp, "test"), cells * 3, "{exp}");
    }
    for r in &per[1..] {
        assert!(r[pc("return")].parse::<f64>().unwrap().is_finite());
        assert!(r[pc("goal_angle")].parse::<f64>().is_ok(), "{r:?}");
        let grouped = r[pc("method")].starts_with("maple");
        assert!(
            r[pc("k")].parse::<usize>().is_ok_and(|k| k >= 1),
            "K of every trained cell: {r:?}"
        );
        if r[pc("split")] == "train" && grouped {
            assert!(r[pc("group")].parse::<usize>().is_ok(), "{r:?}");
        }
        // Every cell with trails (all but the LSTM's) names in train and test
        // rows the group that served the task (a test task's: the
        // classifier's choice), below K; the LSTM, one policy, names none.
        let k: usize = r[pc("k")].parse().unwrap();
        if r[pc("method")] == "lstm" {
            assert_eq!((k, r[pc("group")].as_str()), (1, ""), "{r:?}");
            continue;
        }
        assert!(
            r[pc("group")].parse::<usize>().is_ok_and(|g| g < k),
            "the group of a {} task: {r:?}",
            r[pc("split")]
        );
    }
    assert!(
        long[1..].iter().all(|r| !r[col("k")].is_empty()),
        "K in q3.csv"
    );
    let before = top_files(&small);
    maple_ok(&strs(&args(&small, "3", "depth,grouping,tasks", "1,2")));
    assert_eq!(top_files(&small), before);

    // Killed inside a cell, then rerun: the uninterrupted result.
    let whole = tmp.path().join("whole");
    maple_ok(&strs(&args(&whole, "300", "depth", "1")));
    let cut = tmp.path().join("cut");
    let a = args(&cut, "300", "depth", "1");
    let mut child = maple(&strs(&a))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let second = cut.join("runs/maple-r-racos-N1-m4-s1");
    let start = Instant::now();
    loop {
        let log = std::fs::read_to_string(second.join("log.jsonl")).unwrap_or_default();
        if log.contains("\"run\":\"group-0\"") && log.lines().count() > 30 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the second cell never reached group training"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("the command finished before it could be killed; make it longer");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(!second.join("summary.json").exists());
    let (_, stderr) = maple_ok(&strs(&a));
    assert!(
        stderr.contains("maple-p-racos-N1-m4-s1: finished earlier"),
        "{stderr}"
    );
    assert!(
        stderr.contains("maple-r-racos-N1-m4-s1: resuming from its checkpoint"),
        "{stderr}"
    );
    assert_eq!(
        without_wall(&whole, "q3.csv", "q3_table.json"),
        without_wall(&cut, "q3.csv", "q3_table.json")
    );
    assert_eq!(scored_tasks(&whole), scored_tasks(&cut));
    assert_eq!(
        read(&whole.join("q3_per_task.csv")),
        read(&cut.join("q3_per_task.csv"))
    );
    // The report over the resumed experiment is the uninterrupted one's.
    let (w, c) = (report_rows(&whole), report_rows(&cut));
    assert!(!w.as_array().unwrap().is_empty());
    assert_eq!(w, c);
}

/// `maple experiment report DIR --json`'s rows, without the source label (a path).
fn report_rows(dir: &Path) -> Value {
    let (stdout, _) = maple_ok(&["experiment", "report", dir.to_str().unwrap(), "--json"]);
    let mut v: Value = serde_json::from_str(&stdout).expect("--json prints JSON");
    let rows = v["rows"].as_array_mut().unwrap();
    for r in rows.iter_mut() {
        r.as_object_mut().unwrap().remove("source");
    }
    v["rows"].take()
}

#[test]
fn bad_settings_are_refused_before_the_output_folder_exists() {
    let tmp = temp_dir();
    let out = tmp.path().join("never");
    let o = out.to_str().unwrap();
    for (args, says) in [
        (
            vec!["--env", "PointGoal-v0", "--seeds", "1,1"],
            "seed 1 twice",
        ),
        (
            vec!["--env", "PointGoal-v0", "--train-tasks", "0"],
            "train_tasks must be at least 1",
        ),
        (
            vec!["--env", "PointGoal-v0", "--test-tasks", "0"],
            "--test-tasks",
        ),
        (vec!["--env", "Nope-v0"], "Nope-v0"),
    ] {
        let mut a = vec![
            "bench",
            "compare",
            "--env-steps",
            "10",
            "--methods",
            "single",
            "--optimizers",
            "cmaes",
            "--out",
            o,
        ];
        a.extend(args);
        let (out_, _, stderr) = run(maple(&a));
        assert!(!out_.status.success(), "{a:?}");
        assert!(stderr.contains(says), "{a:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!out.exists(), "{a:?} created {}", out.display());
    }
    let (o2, _, e) = run(maple(&[
        "experiment",
        "q3",
        "--env",
        "PointGoal-v0",
        "--depths",
        "0",
        "--out",
        o,
    ]));
    assert!(!o2.status.success() && e.contains("--depths"), "{e}");
    assert!(!out.exists());
}

/// The snapshot files of a run folder, by name (bytes).
fn snapshot_files(run: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(run.join("snapshots"))
        .unwrap_or_else(|e| panic!("{}: {e}", run.display()))
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// The payload (second line on) of a meta-policy file, parsed.
fn payload(p: &Path) -> Value {
    let text = read(p);
    let (_, body) = text.split_once('\n').unwrap();
    serde_json::from_str(body).unwrap()
}

#[test]
fn snapshots_leave_training_unchanged_and_the_last_is_the_meta_policy() {
    let tmp = temp_dir();
    let snap = tmp.path().join("snap.toml");
    std::fs::write(&snap, "snapshot_every = 2\n").unwrap();
    let train = |out: &Path, config: Option<&Path>| {
        let mut a = vec![
            "train",
            "--env",
            "PointGoal-v0",
            "--method",
            "maple-p",
            "--optimizer",
            "cmaes",
            "--train-tasks",
            "4",
            "--iterations",
            "5",
            "--out",
            out.to_str().unwrap(),
        ];
        if let Some(c) = config {
            a.extend(["--config", c.to_str().unwrap()]);
        }
        maple_ok(&a);
    };
    let (off, on) = (tmp.path().join("off"), tmp.path().join("on"));
    train(&off, None);
    train(&on, Some(&snap));
    assert!(!off.join("snapshots").exists());
    let names: Vec<String> = snapshot_files(&on).into_iter().map(|f| f.0).collect();
    assert_eq!(
        names,
        [
            "index.csv",
            "iter-0000.json",
            "iter-0002.json",
            "iter-0004.json",
            "iter-0005.json"
        ]
    );
    // Taking snapshots changes nothing the run learns (wall times aside).
    for f in ["returns.csv", "train_tasks.csv", "reward_matrix.csv"] {
        assert_eq!(read(&off.join(f)), read(&on.join(f)), "{f}");
    }
    let no_wall = |d: &Path| {
        let mut rows = csv_rows(&d.join("runs.csv"));
        assert_eq!(rows[0].last().unwrap(), "wall_time");
        for r in &mut rows {
            r.pop();
        }
        rows
    };
    assert_eq!(no_wall(&off), no_wall(&on));
    let mut meta_off = payload(&off.join("meta_policy.json"));
    let mut meta_on = payload(&on.join("meta_policy.json"));
    meta_off["config"] = Value::Null;
    meta_on["config"] = Value::Null;
    assert_eq!(meta_off, meta_on);
    // The snapshot at T is the meta-policy; the one at 0 differs from it.
    assert_eq!(
        read(&on.join("snapshots/iter-0005.json")),
        read(&on.join("meta_policy.json"))
    );
    let first = payload(&on.join("snapshots/iter-0000.json"));
    assert_ne!(
        first["policies"],
        payload(&on.join("meta_policy.json"))["policies"]
    );
    // A snapshot is a meta-policy file `maple reuse` reads.
    let reuse_dir = tmp.path().join("reuse");
    std::fs::create_dir_all(&reuse_dir).unwrap();
    std::fs::copy(on.join("config.json"), reuse_dir.join("config.json")).unwrap();
    std::fs::copy(
        on.join("snapshots/iter-0002.json"),
        reuse_dir.join("meta_policy.json"),
    )
    .unwrap();
    maple_ok(&[
        "reuse",
        "--run",
        reuse_dir.to_str().unwrap(),
        "--test-tasks",
        "2",
    ]);
}

fn q2_args(out: &Path, cfg: &str, iterations: &str) -> Vec<String> {
    [
        "experiment",
        "q2",
        "--env",
        "PointGoal-v0",
        "--optimizers",
        "cmaes,trpo",
        "--seeds",
        "1,2",
        "--snapshot-every",
        "2",
        "--test-tasks",
        "3",
        "--train-tasks",
        "3",
        "--iterations",
        iterations,
        "--config",
        cfg,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn experiment_q2_scores_every_snapshot_on_the_same_test_tasks_and_reruns_as_a_no_op() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    let out = tmp.path().join("q2");
    let (stdout, stderr) = maple_ok(&strs(&q2_args(&out, &cfg, "5")));
    let table: Value = serde_json::from_str(&stdout).unwrap();
    assert!(stderr.contains("snapshot 0: test return"), "{stderr}");
    for f in [
        "q2.csv",
        "q2_table.csv",
        "q2_table.json",
        "q2_table.md",
        "test_tasks.csv",
        "q2_test_curve.svg",
        "q2_test_curve.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rows = csv_rows(&out.join("q2.csv"));
    assert_eq!(rows[0].join(","), LONG_HEADER);
    // Every method and seed, on both optimizers, has a point at 0, 2, 4 and 5.
    for (m, o) in [
        ("maple-p", "cmaes"),
        ("maple-r", "cmaes"),
        ("lstm", "cmaes"),
        ("neighbor", "cmaes"),
        ("maple-p", "trpo"),
        ("lstm", "trpo"),
        ("neighbor", "trpo"),
    ] {
        for s in ["1", "2"] {
            let its: Vec<&str> = rows[1..]
                .iter()
                .filter(|r| r[2] == o && r[3] == m && r[4] == s)
                .map(|r| r[5].as_str())
                .collect();
            assert_eq!(its, ["0", "2", "4", "5"], "{m}/{o}/s{s}");
        }
    }
    let lstm_trpo = table["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == "lstm" && r["optimizer"] == "trpo")
        .unwrap();
    assert_eq!(lstm_trpo["seeds"], 2);
    // One set of test tasks for every cell and snapshot; each point is the mean of its returns.
    let mut tasks = Vec::new();
    for e in std::fs::read_dir(out.join("runs")).unwrap() {
        let p = e.unwrap().path();
        let Ok(text) = std::fs::read_to_string(p.join("test_curve.json")) else {
            continue;
        };
        let c: Value = serde_json::from_str(&text).unwrap();
        tasks.push(c["test"]["tasks"].clone());
        for pt in c["points"].as_array().unwrap() {
            let r: Vec<f64> = pt["returns"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(r.len(), 3);
            let mean = r.iter().sum::<f64>() / 3.0;
            assert!((mean - pt["mean_return"].as_f64().unwrap()).abs() < 1e-12);
        }
    }
    assert_eq!(tasks.len(), 16);
    assert!(tasks.windows(2).all(|w| w[0] == w[1]));
    // The per-task file names the group that served each test task for MAPLE
    // (one the meta-policy has), none for the LSTM and Neighbor.
    let per = csv_rows(&out.join("q2_per_task.csv"));
    let pc = |name: &str| per[0].iter().position(|c| c == name).unwrap();
    let tests: Vec<_> = per[1..]
        .iter()
        .filter(|r| r[pc("split")] == "test")
        .collect();
    assert!(!tests.is_empty());
    for r in tests {
        let group = &r[pc("group")];
        if r[pc("method")].starts_with("maple") {
            let k: usize = r[pc("k")].parse().unwrap();
            assert!(group.parse::<usize>().is_ok_and(|g| g < k), "{r:?}");
        } else {
            assert!(group.is_empty(), "{r:?}");
        }
    }
    // The last snapshot's score is the cell's meta-policy scored by reuse on those tasks.
    let before = top_files(&out);
    let (_, stderr) = maple_ok(&strs(&q2_args(&out, &cfg, "5")));
    assert!(stderr.contains("finished earlier"), "{stderr}");
    assert!(!stderr.contains("snapshot 0: test return"), "{stderr}");
    assert_eq!(before, top_files(&out), "a rerun writes the same bytes");
    // Q1 in the same folder reads Q2's cells back (its four methods are among
    // them), and its curves are those of the cells' logs.
    let mut q1 = q2_args(&out, &cfg, "5");
    q1[1] = "q1".into();
    let k = q1.iter().position(|x| x == "--snapshot-every").unwrap();
    q1.drain(k..k + 4); // --snapshot-every 2 --test-tasks 3
    let (_, stderr) = maple_ok(&strs(&q1));
    assert_eq!(
        stderr.matches("finished earlier, read back").count(),
        16,
        "{stderr}"
    );
    assert!(!stderr.contains(": training"), "{stderr}");
    assert!(out.join("q1.csv").is_file());
    // Snapshots cannot be conjured: Q2 with another K into those cells is refused.
    let mut other = q2_args(&out, &cfg, "5");
    let k = other.iter().position(|x| x == "--snapshot-every").unwrap();
    other[k + 1] = "3".into();
    let (o, _, err) = run(maple(&strs(&other)));
    assert!(
        !o.status.success() && err.contains("other settings"),
        "{err}"
    );
}

#[test]
fn experiment_q2_killed_mid_cell_resumes_to_the_uninterrupted_result() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    let args = |out: &Path| -> Vec<String> {
        let mut a = q2_args(out, &cfg, "200");
        let o = a.iter().position(|x| x == "cmaes,trpo").unwrap();
        a[o] = "racos".into();
        a.truncate(a.len() - 1); // no --json
        let k = a.iter().position(|x| x == "--snapshot-every").unwrap();
        a[k + 1] = "50".into();
        a
    };
    let whole = tmp.path().join("whole");
    maple_ok(&strs(&args(&whole)));
    let cut = tmp.path().join("cut");
    let a = args(&cut);
    let mut child = maple(&strs(&a))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let cell = cut.join("runs/maple-r-racos-N2-m3-s1");
    let start = Instant::now();
    loop {
        let log = std::fs::read_to_string(cell.join("log.jsonl")).unwrap_or_default();
        if log.matches("\"run\":\"group-").count() > 120 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "never reached group training"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("the command finished before it could be killed; make it longer");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !cell.join("summary.json").exists(),
        "killed inside the cell"
    );
    let (_, stderr) = run_ok_text(&a);
    assert!(stderr.contains("resuming from its checkpoint"), "{stderr}");
    let strip = |d: &Path| {
        let mut rows = csv_rows(&d.join("q2.csv"));
        for r in &mut rows[1..] {
            r[7].clear();
        }
        rows
    };
    assert_eq!(strip(&whole), strip(&cut));
    for e in std::fs::read_dir(whole.join("runs")).unwrap() {
        let name = e.unwrap().file_name();
        let (w, c) = (whole.join("runs").join(&name), cut.join("runs").join(&name));
        if w.join("snapshots").exists() {
            assert_eq!(snapshot_files(&w), snapshot_files(&c), "{name:?}");
            assert_eq!(
                read(&w.join("test_curve.json")),
                read(&c.join("test_curve.json"))
            );
        }
    }
}

fn run_ok_text(a: &[String]) -> (String, String) {
    maple_ok(&strs(a))
}

fn q4_args(out: &Path, cfg: &str) -> Vec<String> {
    [
        "experiment",
        "q4",
        "--env",
        "PointGoal-v0",
        "--optimizers",
        "cmaes",
        "--seeds",
        "1,2",
        "--finetune-iterations",
        "3",
        "--test-tasks",
        "4",
        "--train-tasks",
        "6",
        "--iterations",
        "15",
        "--config",
        cfg,
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn experiment_q4_maple_starts_fine_tuning_above_none_and_a_killed_run_resumes() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    let whole = tmp.path().join("whole");
    let (stdout, _) = maple_ok(&strs(&q4_args(&whole, &cfg)));
    let table: Value = serde_json::from_str(&stdout).unwrap();
    for f in [
        "q4.csv",
        "q4_table.csv",
        "q4_table.json",
        "q4_table.md",
        "test_tasks.csv",
        "q4_finetune.svg",
        "q4_finetune.png",
    ] {
        assert!(whole.join(f).is_file(), "{f}");
    }
    let rows = csv_rows(&whole.join("q4.csv"));
    assert_eq!(rows[0].join(","), LONG_HEADER);
    for m in ["none", "neighbor", "lstm", "maple-p", "maple-r"] {
        for s in ["1", "2"] {
            let its: Vec<&str> = rows[1..]
                .iter()
                .filter(|r| r[3] == m && r[4] == s)
                .map(|r| r[5].as_str())
                .collect();
            assert_eq!(its, ["0", "1", "2", "3"], "{m}/s{s}");
        }
    }
    // At fine-tune iteration 0, on every seed, MAPLE-P's warm start beats a fresh policy.
    let at0 = |m: &str, s: &str| -> f64 {
        rows[1..]
            .iter()
            .find(|r| r[3] == m && r[4] == s && r[5] == "0")
            .unwrap()[8]
            .parse()
            .unwrap()
    };
    for s in ["1", "2"] {
        assert!(
            at0("maple-p", s) > at0("none", s),
            "seed {s}: maple-p {} vs none {}",
            at0("maple-p", s),
            at0("none", s)
        );
    }
    let row = |m: &str| {
        table["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["method"] == m)
            .unwrap()
            .clone()
    };
    assert!(
        row("maple-p")["first_return_mean"].as_f64().unwrap()
            > row("none")["first_return_mean"].as_f64().unwrap()
    );

    // The figure and the table name CMA-ES's first step of each kind of start
    // (issue 22: fine-tuning figures name their σ₀).
    let sigma = "CMA-ES σ₀ 0.1 from a meta-policy, 0.3 from None";
    assert!(read(&whole.join("q4_table.md")).contains(sigma));
    assert!(read(&whole.join("q4_finetune.svg")).contains(sigma));

    // Killed while fine-tuning, the rerun ends with the same curves.
    let cut = tmp.path().join("cut");
    let a = q4_args(&cut, &cfg);
    let mut child = maple(&strs(&a))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let target = cut.join("runs/maple-r-cmaes-N2-m6-s1/finetune.json");
    let start = Instant::now();
    while !target.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "never fine-tuned"
        );
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    child.wait().unwrap();
    let (stdout2, _) = maple_ok(&strs(&a));
    let strip = |d: &Path| {
        let mut rows = csv_rows(&d.join("q4.csv"));
        for r in &mut rows[1..] {
            r[7].clear();
        }
        rows
    };
    assert_eq!(strip(&whole), strip(&cut));
    let t2: Value = serde_json::from_str(&stdout2).unwrap();
    assert_eq!(table["rows"], t2["rows"]);

    // A CMA-ES fine-tune written before warm starts had their own σ₀ (no
    // `warm_sigma0`) is fine-tuned again, not read back: its poisoned returns
    // are gone and the curves are the ones computed above.
    let file = whole.join("runs/maple-r-cmaes-N2-m6-s1/finetune.json");
    let mut old: Value = serde_json::from_str(&read(&file)).unwrap();
    assert_eq!(old["warm_sigma0"], 0.1, "PointGoal's param_bound is 1");
    old.as_object_mut().unwrap().remove("warm_sigma0");
    for curve in old["curves"].as_array_mut().unwrap() {
        for point in curve.as_array_mut().unwrap() {
            point["ret"] = 1e9.into();
        }
    }
    std::fs::write(&file, serde_json::to_string(&old).unwrap()).unwrap();
    let before = strip(&whole);
    let (stdout3, stderr3) = maple_ok(&strs(&q4_args(&whole, &cfg)));
    assert_eq!(strip(&whole), before);
    let t3: Value = serde_json::from_str(&stdout3).unwrap();
    assert_eq!(table["rows"], t3["rows"]);
    assert!(
        stderr3.contains("maple-r-cmaes-N2-m6-s1: test task 0"),
        "the old fine-tune was not redone: {stderr3}"
    );
}

#[test]
fn maple_finetune_logs_every_iteration_from_the_warm_start_on_each_task() {
    let tmp = temp_dir();
    let run_dir = tmp.path().join("run");
    maple_ok(&[
        "train",
        "--env",
        "PointGoal-v0",
        "--method",
        "maple-r",
        "--optimizer",
        "cmaes",
        "--train-tasks",
        "4",
        "--iterations",
        "4",
        "--out",
        run_dir.to_str().unwrap(),
    ]);
    let go = |start: &str, opt: &str| -> Value {
        let (stdout, _) = maple_ok(&[
            "finetune",
            "--run",
            run_dir.to_str().unwrap(),
            "--test-tasks",
            "2",
            "--optimizer",
            opt,
            "--iterations",
            "3",
            "--start",
            start,
            "--json",
        ]);
        serde_json::from_str(&stdout).unwrap()
    };
    for opt in ["cmaes", "racos", "trpo"] {
        let j = go("meta", opt);
        assert_eq!(j["start"], "maple-r");
        let curves = j["curves"].as_array().unwrap();
        assert_eq!(curves.len(), 2);
        for c in curves {
            let its: Vec<u64> = c
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["iteration"].as_u64().unwrap())
                .collect();
            assert_eq!(its, [0, 1, 2, 3], "{opt}");
        }
        let csv = csv_rows(&run_dir.join(format!("finetune-meta-{opt}-s1.csv")));
        assert_eq!(
            csv[0],
            ["task", "iteration", "env_steps", "wall_s", "return"]
        );
        assert_eq!(csv.len(), 1 + 2 * 4);
    }
    // The warm start is the same policy whatever the optimizer: iteration 0 agrees.
    let (c, t) = (go("meta", "cmaes"), go("meta", "trpo"));
    assert_eq!(c["curves"][0][0]["return"], t["curves"][0][0]["return"]);
    let none = go("none", "cmaes");
    assert_eq!(none["start"], "none");
    // Deterministic: the same command gives the same curves.
    assert_eq!(go("none", "cmaes")["curves"], none["curves"]);
    // Bad input is refused with its reason.
    let (out, _, stderr) = run(maple(&[
        "finetune",
        "--run",
        run_dir.to_str().unwrap(),
        "--test-tasks",
        "0",
        "--optimizer",
        "cmaes",
    ]));
    assert!(!out.status.success());
    assert!(stderr.contains("--test-tasks"), "{stderr}");
}

/// A TRPO-trained meta-policy keeps each sub-policy's trained exploration σ
/// (the one its search logged last), so a TRPO fine-tune continues from it;
/// a meta-policy without one (CMA-ES's) fine-tuned with TRPO says that it
/// explores from `log_std_init` instead.
#[test]
fn a_trpo_meta_policy_keeps_its_trained_sigma_for_fine_tuning() {
    let tmp = temp_dir();
    let cfg = config(tmp.path());
    // MAPLE-P on 4 PointGoal tasks with `optimizer`, into `tmp/<optimizer>`.
    let train = |optimizer: &str, iterations: &str| {
        let dir = tmp.path().join(optimizer);
        maple_ok(&[
            "train",
            "--env",
            "PointGoal-v0",
            "--method",
            "maple-p",
            "--optimizer",
            optimizer,
            "--train-tasks",
            "4",
            "--iterations",
            iterations,
            "--config",
            &cfg,
            "--out",
            dir.to_str().unwrap(),
        ]);
        dir
    };
    let run_dir = train("trpo", "3");
    // The last `policy/std` each group search logged.
    let mut last_std = std::collections::BTreeMap::new();
    for line in read(&run_dir.join("log.jsonl")).lines() {
        let l: Value = serde_json::from_str(line).unwrap();
        let run = l["run"].as_str().unwrap().to_string();
        for m in l["metrics"].as_array().unwrap() {
            if m[0] == "policy/std" && run.starts_with("group-") {
                last_std.insert(run.clone(), m[1].as_f64().unwrap());
            }
        }
    }
    let meta = payload(&run_dir.join("meta_policy.json"));
    let policies = meta["policies"].as_array().unwrap();
    assert_eq!(policies.len(), last_std.len());
    for (p, (label, std)) in policies.iter().zip(&last_std) {
        let ls: Vec<f64> = p["log_std"]
            .as_array()
            .unwrap_or_else(|| panic!("{label} kept no log_std"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(ls.len(), 2, "one per action of PointGoal");
        let mean = ls.iter().map(|v| v.exp()).sum::<f64>() / ls.len() as f64;
        assert!((mean - std).abs() < 1e-12, "{label}: {mean} vs {std}");
        assert!(ls.iter().any(|v| *v != 0.0), "{label}: σ never moved");
    }
    let finetune = |run: &Path| {
        maple_ok(&[
            "finetune",
            "--run",
            run.to_str().unwrap(),
            "--test-tasks",
            "1",
            "--optimizer",
            "trpo",
            "--iterations",
            "1",
        ])
        .1
    };
    let stderr = finetune(&run_dir);
    assert!(!stderr.contains("no trained exploration"), "{stderr}");
    let cmaes_dir = train("cmaes", "2");
    assert!(
        payload(&cmaes_dir.join("meta_policy.json"))["policies"][0]
            .get("log_std")
            .is_none()
    );
    let stderr = finetune(&cmaes_dir);
    assert!(
        stderr.contains("keeps no trained exploration σ") && stderr.contains("1.000"),
        "{stderr}"
    );
}

/// A long CSV of constructed rows: (experiment, method, seed, iteration,
/// return, column, N, m, K).
type Constructed<'a> = (&'a str, &'a str, u64, u64, f64, &'a str, u64, u64, &'a str);

fn write_long(path: &Path, rows: &[Constructed<'_>]) {
    let mut text = format!("{LONG_HEADER}\n");
    for (exp, method, seed, it, ret, column, n, m, k) in rows {
        text.push_str(&format!(
            "{exp},Toy-v0,cmaes,{method},{seed},{it},100,,{ret},{column},constructed,{n},{m},{k}\n"
        ));
    }
    std::fs::write(path, text).unwrap();
}

/// The row of `claim` on `measure` (a prefix of its name) in a report's JSON rows.
fn claim_row<'a>(rows: &'a Value, claim: &str, measure: &str) -> &'a Value {
    rows.as_array()
        .unwrap()
        .iter()
        .find(|r| {
            r["claim"] == claim
                && r["measure"]
                    .as_str()
                    .is_some_and(|m| m.starts_with(measure))
        })
        .unwrap_or_else(|| panic!("no row {claim} / {measure}"))
}

#[test]
fn experiment_report_gives_the_known_verdict_on_constructed_csvs() {
    let tmp = temp_dir();
    let exp = tmp.path().join("exp");
    std::fs::create_dir(&exp).unwrap();
    // Q1: single below maple-r on every seed (a clear win); lstm and single
    // overlapping; maple-p equal to maple-r to every digit.
    let mut q1: Vec<Constructed<'_>> = Vec::new();
    let finals: [(&str, [f64; 3]); 4] = [
        ("single", [10.0, 20.0, 30.0]),
        ("lstm", [12.0, 18.0, 33.0]),
        ("maple-r", [50.0, 61.0, 70.5]),
        ("maple-p", [50.0, 61.0, 70.5]),
    ];
    for (method, values) in finals {
        for (s, v) in values.iter().enumerate() {
            let seed = s as u64 + 1;
            for it in 1..=3u64 {
                q1.push((
                    "q1",
                    method,
                    seed,
                    it,
                    v * it as f64 / 3.0,
                    "current_return",
                    2,
                    4,
                    "2",
                ));
            }
            q1.push(("q1", method, seed, 3, *v, "train_return", 2, 4, "2"));
        }
    }
    write_long(&exp.join("q1.csv"), &q1);
    // Q2: lstm's snapshots all the same (it never left its start), maple-r rising.
    let mut q2: Vec<Constructed<'_>> = Vec::new();
    for seed in 1..=3u64 {
        for it in [0u64, 5, 10] {
            // m = 5: other cells than Q1's (a stuck cell taints every claim on it).
            q2.push((
                "q2",
                "lstm",
                seed,
                it,
                4.0 + seed as f64,
                "test_return",
                2,
                5,
                "1",
            ));
            q2.push((
                "q2",
                "maple-r",
                seed,
                it,
                it as f64 * 3.0 + seed as f64,
                "test_return",
                2,
                5,
                "2",
            ));
        }
    }
    write_long(&exp.join("q2.csv"), &q2);
    // Q3 grouping, per task: maple-r below nogrouping-r on every task (a
    // clear loss); maple-p found one group on every seed (K = 1).
    let mut q3: Vec<Constructed<'_>> = Vec::new();
    let mut per = format!("{PER_TASK_HEADER},goal_angle\n");
    for seed in 1..=3u64 {
        for (method, k, base) in [
            ("nogrouping-r", "1", 100.0),
            ("maple-r", "3", 50.0),
            ("nogrouping-p", "1", 10.0),
            ("maple-p", "1", 12.0),
        ] {
            let tasks: Vec<f64> = (0..4).map(|i| base + i as f64 + seed as f64).collect();
            let mean = tasks.iter().sum::<f64>() / 4.0;
            // m = 6: cells of their own again.
            q3.push((
                "q3-grouping",
                method,
                seed,
                10,
                mean,
                "test_return",
                2,
                6,
                k,
            ));
            for (i, t) in tasks.iter().enumerate() {
                per.push_str(&format!(
                    "q3-grouping,Toy-v0,cmaes,{method},{seed},2,6,{k},test_return,10,test,{i},,{t},0.{i}\n"
                ));
            }
        }
    }
    write_long(&exp.join("q3.csv"), &q3);
    std::fs::write(exp.join("q3_per_task.csv"), per).unwrap();

    let out = tmp.path().join("claims");
    let (stdout, _) = maple_ok(&[
        "experiment",
        "report",
        exp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let json: Value = serde_json::from_str(&stdout).unwrap();
    let rows = &json["rows"];
    let verdict = |claim: &str, measure: &str| claim_row(rows, claim, measure)["verdict"].clone();
    // A clear win, overlapping seeds, equal cells (Q1, seed level).
    let win = claim_row(
        rows,
        "single < maple-r (training tasks)",
        "current_return, final",
    );
    assert_eq!(win["verdict"], "reproduced", "{win}");
    assert_eq!(win["data"], "seed-level only");
    assert_eq!(win["wins"], 3);
    assert!(win["diff"]["low"].as_f64().unwrap() > 0.0);
    assert_eq!(
        verdict("single < lstm (training tasks)", "current_return, final"),
        "not separated"
    );
    let equal = claim_row(rows, "maple-r < maple-p (training tasks)", "train_return");
    assert_eq!(equal["verdict"], "degenerate");
    assert!(
        equal["reason"]
            .as_str()
            .unwrap()
            .contains("equal to every digit"),
        "{equal}"
    );
    // An untrained method (Q2).
    let stuck = claim_row(rows, "lstm < maple-r (test tasks)", "test_return, last");
    assert_eq!(stuck["verdict"], "degenerate");
    assert!(
        stuck["reason"]
            .as_str()
            .unwrap()
            .contains("lstm never left its start"),
        "{stuck}"
    );
    // A clear loss and K = 1 (Q3, per task).
    let loss = claim_row(rows, "nogrouping-r < maple-r", "test_return");
    assert_eq!(loss["verdict"], "reversed", "{loss}");
    assert_eq!(loss["data"], "per task");
    assert!(loss["diff"]["high"].as_f64().unwrap() < 0.0);
    let k1 = claim_row(rows, "nogrouping-p < maple-p", "test_return");
    assert_eq!(k1["verdict"], "degenerate");
    assert!(
        k1["reason"]
            .as_str()
            .unwrap()
            .contains("K = 1 on every seed"),
        "{k1}"
    );
    // Claims without cells are listed as such.
    assert_eq!(verdict("maple-p starts above none", ""), "no data");
    // The files, the rule in every table's header, and a rerun into the same folder.
    for f in ["claims.md", "claims.csv", "claims.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let md = read(&out.join("claims.md"));
    assert!(md.contains("Rule: d = B − A paired by seed") && md.contains("10000 bootstrap"));
    assert!(md.contains("| **reproduced** |") && md.contains("No data:"));
    let csv = csv_rows(&out.join("claims.csv"));
    assert!(csv[0].contains(&"rule".to_string()) && csv[0].contains(&"ci_low".to_string()));
    maple_ok(&[
        "experiment",
        "report",
        exp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        read(&out.join("claims.md")),
        md,
        "the same bytes on a rerun"
    );

    // One seed only: degenerate.
    let one = tmp.path().join("one-q1.csv");
    write_long(
        &one,
        &q1.iter().copied().filter(|r| r.2 == 1).collect::<Vec<_>>(),
    );
    let (stdout, _) = maple_ok(&["experiment", "report", one.to_str().unwrap(), "--json"]);
    let json: Value = serde_json::from_str(&stdout).unwrap();
    let r = claim_row(
        &json["rows"],
        "single < maple-r (training tasks)",
        "current_return, final",
    );
    assert_eq!(r["verdict"], "degenerate");
    assert!(
        r["reason"].as_str().unwrap().contains("fewer than 2 seeds"),
        "{r}"
    );

    // Errors: a clear message and a non-zero exit, never a panic.
    let bad = tmp.path().join("bad");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(
        bad.join("q1.csv"),
        format!("{LONG_HEADER}\nq1,Toy-v0,cmaes,single,x,1,1,,1,current_return,m,2,4,\n"),
    )
    .unwrap();
    let foreign = tmp.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    for (args, says) in [
        (
            vec![tmp.path().join("nope").to_str().unwrap().to_string()],
            "does not exist",
        ),
        (
            vec![bad.to_str().unwrap().to_string()],
            "`seed` is not a valid",
        ),
        (
            vec![foreign.to_str().unwrap().to_string()],
            "holds no experiment CSV",
        ),
        (
            vec![
                exp.to_str().unwrap().to_string(),
                "--out".into(),
                foreign.to_str().unwrap().to_string(),
            ],
            "is not empty",
        ),
    ] {
        let mut a = vec!["experiment".to_string(), "report".into()];
        a.extend(args);
        let (o, _, stderr) = run(maple(&strs(&a)));
        assert!(!o.status.success(), "{a:?}");
        assert!(stderr.contains(says), "{a:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    assert_eq!(read(&foreign.join("notes.txt")), "mine");
}

/// The first `<text>` of an SVG file, whitespace collapsed: a figure's title.
fn svg_title(p: &Path) -> String {
    let text = read(p);
    let doc = roxmltree::Document::parse(&text).unwrap();
    let t = doc.descendants().find(|n| n.has_tag_name("text")).unwrap();
    let s: String = t
        .descendants()
        .filter(|d| d.is_text())
        .filter_map(|d| d.text())
        .collect();
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn experiment_report_html_is_one_self_contained_page_with_the_claims_figures_and_cells() {
    let tmp = temp_dir();
    let (exp, report) = maple_tests::html_report(tmp.path());
    let page = read(&report.join("report.html"));
    for f in ["claims.md", "claims.csv", "claims.json"] {
        assert!(report.join(f).is_file(), "{f} beside report.html");
    }
    // Self-contained: no script, no network, no file it needs beside it.
    let lower = page.to_ascii_lowercase();
    for bad in [
        "<script",
        "http://",
        "https://",
        "onload",
        "foreignobject",
        "<img",
        "<link",
        "src=",
    ] {
        assert!(!lower.contains(bad), "{bad} in report.html");
    }
    // Well-formed: it parses as XML, one html root.
    let opts = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..Default::default()
    };
    let doc = roxmltree::Document::parse_with_options(&page, opts)
        .unwrap_or_else(|e| panic!("report.html is not well-formed: {e}"));
    assert_eq!(doc.root_element().tag_name().name(), "html");
    let text_of = |n: roxmltree::Node<'_, '_>| -> String {
        let s: String = n
            .descendants()
            .filter(|d| d.is_text())
            .filter_map(|d| d.text())
            .collect();
        s.split_whitespace().collect::<Vec<_>>().join(" ")
    };
    // The claims rows: one per row with data of claims.json, in its order.
    let json: Value = serde_json::from_str(&read(&report.join("claims.json"))).unwrap();
    let expected: Vec<&Value> = json["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["verdict"] != "no data")
        .collect();
    let rows: Vec<roxmltree::Node<'_, '_>> = doc
        .descendants()
        .filter(|n| {
            n.has_tag_name("tr")
                && n.attribute("class")
                    .is_some_and(|c| c.starts_with("claim "))
        })
        .collect();
    assert!(!expected.is_empty());
    assert_eq!(rows.len(), expected.len());
    for (tr, r) in rows.iter().zip(&expected) {
        let tds: Vec<String> = tr
            .children()
            .filter(|c| c.is_element())
            .map(text_of)
            .collect();
        assert_eq!(tds.len(), 14);
        assert_eq!(tds[1], r["claim"].as_str().unwrap());
        assert_eq!(tds[11], r["verdict"].as_str().unwrap());
    }
    assert!(page.contains("<b>Rule:</b> d = B − A paired by seed"));
    // Every figure of the folder, inline, captioned by its title; the hostile one escaped.
    let mut svgs: Vec<std::path::PathBuf> = std::fs::read_dir(&exp)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .collect();
    svgs.sort();
    assert_eq!(svgs.len(), 3, "q1_env_steps, q1_iterations, zz_hostile");
    let captions: Vec<String> = doc
        .descendants()
        .filter(|n| n.has_tag_name("figcaption"))
        .map(text_of)
        .collect();
    assert_eq!(captions.len(), svgs.len());
    for (svg, caption) in svgs.iter().zip(&captions) {
        let title = svg_title(svg);
        assert!(caption.starts_with(&title), "{caption} / {title}");
    }
    assert!(page.contains("Extra &amp; &lt;hostile&gt; figure"));
    let inline = doc
        .descendants()
        .filter(|n| n.tag_name().name() == "svg")
        .count();
    assert_eq!(inline, svgs.len());
    // The settings and scale, and the cells with their relative links and wall times.
    assert!(page.contains("Q1 on PointGoal-v0: training returns (m = 3, N = 2, T ≤ 3, 2 seeds)"));
    let links: Vec<&str> = doc
        .descendants()
        .filter(|n| n.has_tag_name("a"))
        .filter_map(|n| n.attribute("href"))
        .filter(|h| h.contains("/runs/"))
        .collect();
    assert!(
        links.contains(&"../exp/runs/maple-r-racos-N2-m3-s2/"),
        "{links:?}"
    );
    for l in &links {
        assert!(l.starts_with("../exp/runs/"), "{l}");
        assert!(report.join(l).join("summary.json").is_file(), "{l}");
    }
    let cells = text_of(
        doc.descendants()
            .find(|n| n.has_tag_name("h3") && text_of(*n).starts_with("Cells"))
            .unwrap()
            .next_sibling_element()
            .unwrap(),
    );
    assert!(
        cells.starts_with("8 cells; wall time of the 8 timed:"),
        "{cells}"
    );

    // A rerun writes the same page; --html needs --out.
    let (o, _, stderr) = run(maple(&[
        "experiment",
        "report",
        exp.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
        "--html",
    ]));
    assert!(o.status.success(), "{stderr}");
    assert_eq!(read(&report.join("report.html")), page);
    let (o, _, stderr) = run(maple(&[
        "experiment",
        "report",
        exp.to_str().unwrap(),
        "--html",
    ]));
    assert!(!o.status.success());
    assert!(stderr.contains("--out"), "{stderr}");
}
