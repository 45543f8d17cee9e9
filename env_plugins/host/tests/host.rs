//! The host's API against real plugins: the toy cdylib (built as a
//! dev-dependency), the C example and the loading-error fixtures compiled
//! here with the system C compiler.

use maple_core::env::{Env, EnvError, EnvFactory, EnvSpec};
use maple_env_host::{CheckConfig, HostError, Registry, check_env, matches_discovery_pattern};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// libmaple_env_toy.so, built by cargo as a dev-dependency next to the test executable.
fn toy_lib() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let name = format!("libmaple_env_toy{}", std::env::consts::DLL_SUFFIX);
    exe.ancestors()
        .skip(1)
        .take(2)
        .flat_map(|d| [d.join(&name), d.join("deps").join(&name)])
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "{name} not found near {}; build maple-env-toy",
                exe.display()
            )
        })
}

fn toy() -> Registry {
    let mut r = Registry::new();
    r.add_path(&toy_lib()).expect("the toy plugin loads");
    r
}

fn compile(src: &str, dir: &Path, name: &str, defines: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut cmd = Command::new(std::env::var("CC").unwrap_or_else(|_| "cc".into()));
    cmd.args(["-shared", "-fPIC", "-I"])
        .arg(repo().join("env_plugins/abi/include"))
        .arg(repo().join(src))
        .arg("-o")
        .arg(&out);
    for d in defines {
        cmd.arg(format!("-D{d}"));
    }
    let st = cmd.arg("-lm").status().expect("run cc");
    assert!(st.success(), "compiling {src} {defines:?}");
    out
}

#[test]
fn toy_plugin_declares_its_envs() {
    let r = toy();
    let envs = r.envs();
    let ids: Vec<&str> = envs.iter().map(|e| e.spec.id.as_str()).collect();
    assert_eq!(ids, ["PointGoal-v0", "Pendulum-v0"]);
    let pg = &envs[0].spec;
    assert_eq!((pg.obs_dim, pg.act_dim, pg.max_episode_steps), (2, 2, 50));
    assert_eq!(pg.act_low, [-1.0, -1.0]);
    assert_eq!(pg.task_params[0].name, "goal_angle");
    assert_eq!(envs[1].spec.task_params.len(), 2);
    assert_eq!(envs[0].plugin_name, "maple-env-toy");
    assert!(matches_discovery_pattern(toy_lib().file_name().unwrap()));
}

#[test]
fn factory_refuses_bad_task_params_naming_them() {
    let f = toy().factory("Pendulum-v0").unwrap();
    let err = |t: &[f64]| match f.make(t) {
        Err(EnvError::InvalidArgument(m)) => m,
        Err(e) => panic!("wrong error kind {e}"),
        Ok(_) => panic!("{t:?} accepted"),
    };
    assert!(err(&[1.0]).contains("takes 2 task parameters (length, mass), got 1"));
    assert!(err(&[1.0, f64::NAN]).contains("`mass` = NaN"));
    assert!(err(&[1.6, 1.0]).contains("`length` = 1.6 is outside [0.5, 1.5]"));
    assert!(f.make(&[0.5, 1.5]).is_ok());
}

fn episode(env: &mut dyn Env, seed: u64, action: &[f64]) -> (Vec<f64>, u32, bool) {
    let s = env.spec().clone();
    let mut obs = vec![0.0; s.obs_dim];
    env.reset(seed, &mut obs).unwrap();
    let mut trace = obs.clone();
    let mut n = 0;
    loop {
        let st = env.step(action, &mut obs, &mut []).unwrap();
        n += 1;
        trace.extend_from_slice(&obs);
        trace.push(st.reward);
        if st.done() {
            return (trace, n, st.truncated);
        }
    }
}

#[test]
fn host_env_truncates_clips_and_refuses_steps_outside_an_episode() {
    let f = toy().factory("PointGoal-v0").unwrap();
    let mut env = f.make(&[1.0]).unwrap();
    let mut obs = [0.0; 2];
    assert!(
        env.step(&[0.0, 0.0], &mut obs, &mut []).is_err(),
        "step before reset"
    );
    let (at_bounds, n, truncated) = episode(&mut *env, 3, &[1.0, -1.0]);
    assert_eq!((n, truncated), (50, true));
    assert!(
        env.step(&[0.0, 0.0], &mut obs, &mut []).is_err(),
        "step after truncation is refused"
    );
    let (beyond, _, _) = episode(&mut *env, 3, &[7.0, -1e300]);
    assert_eq!(at_bounds, beyond, "actions are clipped into [-1, 1]");
    let mut wrong = [0.0; 3];
    env.reset(0, &mut obs).unwrap();
    assert!(matches!(
        env.step(&[0.0, 0.0], &mut wrong, &mut []),
        Err(EnvError::InvalidArgument(_))
    ));
    // Reward terms are reported and sum to the reward.
    let mut terms = [0.0; 2];
    let st = env.step(&[0.5, 0.5], &mut obs, &mut terms).unwrap();
    assert!((st.reward - terms.iter().sum::<f64>()).abs() < 1e-12);
}

#[test]
fn spec_override_narrows_task_bounds_and_refuses_other_changes() {
    let r = toy();
    let mut spec: EnvSpec = r.factory("PointGoal-v0").unwrap().spec().clone();
    spec.task_params[0].high = 1.0;
    spec.max_episode_steps = 10;
    let f = r
        .factory_with_options("PointGoal-v0", None, Some(spec.clone()))
        .unwrap();
    assert!(
        f.make(&[2.0]).is_err(),
        "the override's bounds are enforced"
    );
    let mut env = f.make(&[0.5]).unwrap();
    assert_eq!(
        episode(&mut *env, 0, &[0.0, 0.0]).1,
        10,
        "the override's step limit"
    );
    let mut bad = spec;
    bad.obs_dim = 3;
    let e = r
        .factory_with_options("PointGoal-v0", None, Some(bad))
        .err()
        .unwrap();
    assert!(matches!(e, HostError::SpecOverride { .. }), "{e}");
}

#[test]
fn options_reach_the_plugin() {
    let r = toy();
    let f = r
        .factory_with_options("PointGoal-v0", Some("work=10"), None)
        .unwrap();
    assert!(f.make(&[0.0]).is_ok());
    let f = r
        .factory_with_options("PointGoal-v0", Some("turbo"), None)
        .unwrap();
    let e = f.make(&[0.0]).err().unwrap().to_string();
    assert!(
        e.contains("unknown option `turbo`") && e.contains("libmaple_env_toy"),
        "{e}"
    );
}

#[test]
fn toy_envs_pass_the_conformance_checker() {
    let r = toy();
    for id in ["PointGoal-v0", "Pendulum-v0"] {
        let report = check_env(&*r.factory(id).unwrap(), &CheckConfig::default());
        assert!(report.passed(), "{report:#?}");
    }
}

#[test]
fn instances_are_created_concurrently_and_moved_between_threads() {
    let f: Arc<dyn EnvFactory> = toy().factory("Pendulum-v0").unwrap();
    let reference = episode(&mut *f.make(&[1.0, 1.0]).unwrap(), 11, &[0.3]).0;
    let handles: Vec<_> = (0..4)
        .map(|_| {
            let f = Arc::clone(&f);
            std::thread::spawn(move || f.make(&[1.0, 1.0]).unwrap())
        })
        .collect();
    for h in handles {
        let mut env = h.join().unwrap();
        let got = std::thread::spawn(move || episode(&mut *env, 11, &[0.3]).0)
            .join()
            .unwrap();
        assert_eq!(got, reference, "determinism across threads");
    }
}

#[test]
fn the_c_example_loads_and_passes() {
    let dir = tempfile::tempdir().unwrap();
    let lib = compile(
        "env_plugins/examples/c_point_mass/point_mass.c",
        dir.path(),
        "libmaple_env_c_point_mass.so",
        &[],
    );
    let r = Registry::discover_in(None, Some(dir.path().as_os_str()), &[]).unwrap();
    let report = check_env(
        &*r.factory("CPointMass-v0").unwrap(),
        &CheckConfig::default(),
    );
    assert!(report.passed(), "{report:#?}");
    assert_eq!(r.plugins()[0].path(), lib);
}

#[test]
fn every_broken_table_is_refused_with_a_precise_message() {
    let dir = tempfile::tempdir().unwrap();
    let desc = size_of::<maple_env_abi::MapleEnvDesc>();
    let table = size_of::<maple_env_abi::MapleEnvPlugin>();
    let sizes = format!(
        "env #0: struct_size {} differs from env_desc_size {desc}",
        desc + 8
    );
    let small = format!("table_size 16 is smaller than sizeof(MapleEnvPlugin) = {table}");
    let cases = [
        ("NO_ENTRY", "no entry symbol `maple_env_entry`"),
        ("WRONG_MAJOR", "ABI major version 2, this maple speaks 1"),
        ("SIZES", sizes.as_str()),
        ("SMALL_TABLE", small.as_str()),
        ("NULL_FN", "table field `step` is NULL"),
        ("NO_ENVS", "declares no envs (n_envs = 0)"),
        (
            "BAD_BOUNDS",
            "env #0: `BadTable-v0`: action bounds [-1, -1] of dimension 0 are not finite with low < high",
        ),
        (
            "BAD_PARAM",
            "task parameter `speed`: bounds [0, 1] with default 2",
        ),
        ("ZERO_STEPS", "max_episode_steps is 0"),
        ("ZERO_OBS", "obs_dim is 0"),
        ("BAD_UTF8", "env #0: id is not valid UTF-8"),
        ("NULL_TABLE", "maple_env_entry returned NULL"),
    ];
    for (variant, problem) in cases {
        let lib = compile(
            "env_plugins/fixtures/bad_tables.c",
            dir.path(),
            &format!("bad_{variant}.so"),
            &[&format!("VARIANT={variant}")],
        );
        let e = Registry::load(&lib)
            .err()
            .unwrap_or_else(|| panic!("{variant} loaded"));
        let msg = e.to_string();
        let file = format!("plugin {}: ", lib.display());
        assert!(
            msg.starts_with(&file) && msg.contains(problem),
            "{variant}: expected `{file}…{problem}…`, got `{msg}`"
        );
    }
    let e = Registry::load(&repo().join("env_plugins/fixtures/not_a_library.so")).unwrap_err();
    assert!(matches!(e, HostError::NotALibrary { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("not_a_library.so: not a loadable shared library")
    );
}

#[test]
fn discovery_only_takes_files_matching_the_pattern() {
    let dir = tempfile::tempdir().unwrap();
    compile(
        "env_plugins/fixtures/bad_tables.c",
        dir.path(),
        "bad_major.so",
        &["VARIANT=WRONG_MAJOR"],
    );
    std::fs::copy(
        repo().join("env_plugins/fixtures/not_a_library.so"),
        dir.path().join("notes.so"),
    )
    .unwrap();
    let r = Registry::discover_in(Some(dir.path()), None, &[]).unwrap();
    assert!(r.envs().is_empty(), "non-matching files are ignored");
    // A broken file that does match is an error naming it.
    let broken = dir.path().join("libmaple_env_broken.so");
    std::fs::rename(dir.path().join("bad_major.so"), &broken).unwrap();
    let e = Registry::discover_in(Some(dir.path()), None, &[]).unwrap_err();
    assert!(
        e.to_string()
            .contains(&format!("plugin {}: ABI major version 2", broken.display())),
        "{e}"
    );
}
