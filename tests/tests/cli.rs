//! The command line as a user meets it: `maple` without a subcommand trains,
//! `--help` lists every choice and default, a wrong value names the choices,
//! and a backend table's limits are checked before anything is written.

use maple_tests::{maple, run, temp_dir};
use serde_json::Value;
use std::path::Path;

/// The train flags of a small, fast run on the toy PointGoal task.
fn small_run(out: &Path) -> Vec<String> {
    [
        "--env",
        "PointGoal-v0",
        "--optimizer",
        "racos",
        "--method",
        "maple-r",
        "--train-tasks",
        "4",
        "--depth",
        "1",
        "--iterations",
        "2",
        "--seed",
        "3",
        "--threads",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is JSON: {e}", path.display()))
}

fn without_wall_times(mut v: Value) -> Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("wall_time");
        o.remove("stage_times");
    }
    v
}

#[test]
fn maple_without_a_subcommand_trains_like_maple_train() {
    let tmp = temp_dir();
    let (a, b) = (tmp.path().join("plain"), tmp.path().join("train"));
    let plain: Vec<String> = small_run(&a);
    let mut train = vec!["train".to_string()];
    train.extend(small_run(&b));
    for args in [&plain, &train] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (out, _, stderr) = run(maple(&args));
        assert!(out.status.success(), "maple {args:?} failed: {stderr}");
    }
    // The artifact (header, checksum, config, policies) is the same to the byte.
    let artifact = |d: &Path| std::fs::read(d.join("meta_policy.json")).expect("an artifact");
    assert!(artifact(&a) == artifact(&b), "the two artifacts differ");
    let (sa, sb) = (
        without_wall_times(read_json(&a.join("summary.json"))),
        without_wall_times(read_json(&b.join("summary.json"))),
    );
    assert_eq!(sa, sb);
    assert_eq!(sa["optimizer"], "racos");
    assert_eq!(sa["train_tasks"], 4);
    let cfg = read_json(&a.join("config.json"));
    assert_eq!(cfg["optimizer"], "racos");
    assert_eq!(cfg["racos"]["mode"]["parallel"]["batch"], 8);
}

#[test]
fn train_help_lists_the_choices_and_every_default() {
    let (out, stdout, stderr) = run(maple(&["train", "--help"]));
    assert!(out.status.success(), "{stderr}");
    for needle in [
        "maple-p",
        "maple-r",
        "single",
        "nogrouping-p",
        "nogrouping-r",
        "lstm",
        "none",
        "cmaes",
        "racos",
        "trpo",
        "mlp:H1,H2",
        "[default: maple-r]",
        "[default: cmaes]",
        "[default: linear]",
        "[default: PointGoal-v0]",
        "[default: 40]",
        "[default: 2]",
        "[default: 100]",
        "[default: 0]",
    ] {
        assert!(
            stdout.contains(needle),
            "`{needle}` missing from:\n{stdout}"
        );
    }
    // Every flag has help text: no option line stands alone.
    let lines: Vec<&str> = stdout.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        if t.starts_with("--") || t.starts_with("-h") {
            let next = lines.get(i + 1).map_or("", |n| n.trim());
            assert!(
                !next.is_empty() && !next.starts_with("--"),
                "flag without help: {t}"
            );
        }
    }

    let (out, stdout, stderr) = run(maple(&["--help"]));
    assert!(out.status.success(), "{stderr}");
    for job in [
        "maple --env",
        "maple train",
        "maple reuse",
        "maple envs list",
        "maple envs check",
        "maple bench",
    ] {
        assert!(stdout.contains(job), "no `{job}` example in:\n{stdout}");
    }
}

#[test]
fn a_wrong_value_names_the_choices() {
    for (args, choices) in [
        (
            vec!["train", "--method", "mapel"],
            "maple-p, maple-r, single, nogrouping-p, nogrouping-r, lstm, none",
        ),
        (vec!["--optimizer", "adam"], "cmaes, racos, trpo"),
        (vec!["train", "--policy", "cnn"], "linear, mlp:H1,H2"),
        (
            vec!["bench", "optimizers", "--optimizer", "pso"],
            "cmaes, cmaes-full, sep-cmaes, racos, sracos, racos-parallel",
        ),
    ] {
        let (out, _, stderr) = run(maple(&args));
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(
            stderr.contains(args[args.len() - 1]) && stderr.contains(choices),
            "{args:?}: {stderr}"
        );
    }
    // A subcommand after train flags is refused, not silently ignored.
    let (out, _, stderr) = run(maple(&["--env", "PointGoal-v0", "train"]));
    assert!(!out.status.success());
    assert!(stderr.contains("train"), "{stderr}");
}

#[test]
fn backend_limits_are_checked_before_the_run_folder_is_made() {
    let tmp = temp_dir();
    let cfg = tmp.path().join("c.toml");
    for (table, needle) in [
        ("[cmaes]\npopsize = 1\n", "popsize"),
        ("[cmaes]\nseed = 4\n", "run's seed"),
    ] {
        std::fs::write(&cfg, table).unwrap();
        let out_dir = tmp.path().join("never");
        let (out, _, stderr) = run(maple(&[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ]));
        assert!(!out.status.success(), "{table} accepted");
        assert!(stderr.contains(needle), "{table}: {stderr}");
        assert!(!out_dir.exists(), "{table}: a run folder was made");
    }
}

#[test]
fn flags_override_the_config_file_and_env_steps_is_applied() {
    let tmp = temp_dir();
    let cfg = tmp.path().join("c.toml");
    std::fs::write(
        &cfg,
        "method = \"single\"\ntrain_tasks = 2\niterations = 2\nseed = 9\n[cmaes]\npopsize = 6\n",
    )
    .unwrap();
    let out_dir = tmp.path().join("run");
    let (out, _, stderr) = run(maple(&[
        "--config",
        cfg.to_str().unwrap(),
        "--seed",
        "4",
        "--env-steps",
        "500",
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    assert!(out.status.success(), "{stderr}");
    let c = read_json(&out_dir.join("config.json"));
    // From the file, the flags, and the defaults of what neither gives.
    assert_eq!(c["method"], "single");
    assert_eq!(c["train_tasks"], 2);
    assert_eq!(c["seed"], 4);
    assert_eq!(c["env_steps"], 500);
    assert_eq!(c["cmaes"]["popsize"], 6);
    assert_eq!(c["cmaes"]["full_max_dim"], 100);
    assert_eq!(c["depth"], 2);
}

/// `--preset paper` is the paper's setting and runs (here for one iteration on
/// the toy env, so that a user with a bigger machine can trust it at scale);
/// flags override the preset.
#[test]
fn issue_13_the_paper_preset_trains_for_a_few_iterations() {
    let tmp = temp_dir();
    let out = tmp.path().join("paper");
    let out_s = out.to_str().expect("utf-8 path");
    let (o, _, stderr) = run(maple(&[
        "train",
        "--preset",
        "paper",
        "--env",
        "PointGoal-v0",
        "--train-tasks",
        "3",
        "--iterations",
        "1",
        "--seed",
        "2",
        "--out",
        out_s,
    ]));
    assert!(o.status.success(), "{stderr}");
    let cfg = read_json(&out.join("config.json"));
    assert_eq!(cfg["optimizer"], "trpo");
    assert_eq!(cfg["policy"], "mlp:64,64");
    assert_eq!(cfg["depth"], 2);
    assert_eq!(cfg["train_tasks"], 3, "a flag overrides the preset");
    assert_eq!(cfg["ddcrp"]["alpha"], 0.05);
    assert_eq!(cfg["trpo"]["gamma"], 0.99);
    let returns = std::fs::read_to_string(out.join("returns.csv")).expect("returns.csv");
    assert!(returns.starts_with("iteration,env_steps,current_return,optimizer_return\n"));
}

/// `maple bench learning` (no other test ran it, and a size check had made
/// it refuse every run): each optimizer and seed trains to its env-step
/// budget, the combined files are written, the numbers do not depend on the
/// thread count, and bad settings are refused before any folder is made.
#[test]
fn bench_learning_runs_every_optimizer_to_its_budget_and_refuses_bad_settings() {
    let tmp = temp_dir();
    let bench = |out: &Path, threads: &str| {
        let (o, stdout, stderr) = run(maple(&[
            "bench",
            "learning",
            "--env",
            "PointGoal-v0",
            "--optimizers",
            "cmaes,racos,trpo",
            "--seeds",
            "1,2",
            "--env-steps",
            "3000",
            "--trpo-policy",
            "mlp:8",
            "--eval-episodes",
            "2",
            "--threads",
            threads,
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]));
        assert!(o.status.success(), "{stderr}");
        serde_json::from_str::<Value>(&stdout).expect("--json prints JSON")
    };
    let one = bench(&tmp.path().join("t1"), "1");
    let runs = one["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 6, "3 optimizers × 2 seeds");
    for r in runs {
        let steps = r["env_steps"].as_u64().unwrap();
        assert!((3000..6000).contains(&steps), "stops at its budget: {r}");
        assert!(r["final_return"].as_f64().unwrap().is_finite());
    }
    for f in [
        "learning.csv",
        "learning.json",
        "learning_episodes.svg",
        "learning_episodes.png",
    ] {
        assert!(tmp.path().join("t1").join(f).is_file(), "{f}");
    }
    let two = bench(&tmp.path().join("t2"), "2");
    let numbers = |v: &Value| -> Vec<Value> {
        v["runs"]
            .as_array()
            .unwrap()
            .iter()
            .cloned()
            .map(without_wall_times)
            .collect()
    };
    assert_eq!(
        numbers(&one),
        numbers(&two),
        "same numbers at 1 and 2 threads"
    );
    for (flag, value, says) in [
        ("--env-steps", "0", "env_steps must be at least 1"),
        ("--seeds", "4,4", "seed 4 twice"),
        ("--eval-episodes", "0", "eval_episodes"),
    ] {
        let out = tmp.path().join("refused");
        let (o, _, stderr) = run(maple(&[
            "bench",
            "learning",
            "--env",
            "PointGoal-v0",
            flag,
            value,
            "--out",
            out.to_str().unwrap(),
        ]));
        assert_eq!(o.status.code(), Some(1), "{flag} {value}: {stderr}");
        assert!(stderr.contains(says), "{stderr}");
        assert!(!out.exists(), "{flag} {value} left a folder");
    }
}
