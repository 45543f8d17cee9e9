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

/// What [`build_fixture`] builds.
#[derive(Debug, Clone, Copy)]
enum Build {
    /// A shared library (`-shared -fPIC`).
    Plugin,
    /// An executable.
    Program,
}

/// Compiles the C file `src` (relative to the repository, or absolute) with
/// the system compiler (`$CC`, else `cc`) against the header folder `include`
/// (relative to the repository) into `out`, with `flags` (`-D…`, `-l…`) after
/// the output; every plugin and program of these tests is built so.
fn build_fixture(
    src: impl AsRef<Path>,
    include: &str,
    out: &Path,
    build: Build,
    flags: &[&str],
) -> PathBuf {
    let src = src.as_ref();
    let mut cmd = Command::new(std::env::var("CC").unwrap_or_else(|_| "cc".into()));
    if let Build::Plugin = build {
        cmd.args(["-shared", "-fPIC"]);
    }
    cmd.arg("-I")
        .arg(repo().join(include))
        .arg(repo().join(src))
        .arg("-o")
        .arg(out)
        .args(flags);
    let st = cmd.status().expect("run cc");
    assert!(
        st.success(),
        "compiling {} against {include} {flags:?}",
        src.display()
    );
    out.to_path_buf()
}

/// What a program built against the header folder `include` prints with
/// `printf(<args>)` (sizes and offsets of the header's structs).
fn print_from_header(include: &str, args: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("size.c");
    std::fs::write(
        &src,
        format!(
            "#include <stdio.h>\n#include <stddef.h>\n#include \"maple_env.h\"\n\
             int main(void) {{ printf({args}); return 0; }}\n"
        ),
    )
    .unwrap();
    let exe = build_fixture(&src, include, &dir.path().join("size"), Build::Program, &[]);
    String::from_utf8(Command::new(&exe).output().unwrap().stdout).unwrap()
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
    // Declared key=value options (ABI 1.1) are refused by the host before any create.
    let e = r
        .factory_with_options("PointGoal-v0", Some("turbo=1"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("PointGoal-v0") && e.contains("unknown option `turbo` (known: work (integer"),
        "{e}"
    );
    let e = r
        .factory_with_options("PointGoal-v0", Some("work=-1"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("option work=\"-1\": expected integer in [0, "),
        "{e}"
    );
    // Normalised: spaces dropped, the plugin sees `work=3`.
    let f = r
        .host_factory("PointGoal-v0", Some(" work = 3 ,"), None)
        .unwrap();
    assert_eq!(f.options(), Some("work=3"));
}

#[test]
fn toy_envs_pass_the_conformance_checker() {
    let r = toy();
    for id in ["PointGoal-v0", "Pendulum-v0"] {
        let report = check_env(
            &r.host_factory(id, None, None).unwrap(),
            &CheckConfig::default(),
        );
        assert!(report.passed(), "{report:#?}");
        // Every ABI 1.1 check is exercised on the toy envs (none skipped);
        // Pendulum-v0 does not render (ABI 1.2), so its two frame checks skip.
        let skipped: Vec<&str> = report.skipped().map(|c| c.name).collect();
        let expected: &[&str] = if id == "Pendulum-v0" {
            &["render_frames", "render_keeps_trajectory"]
        } else {
            &[]
        };
        assert_eq!(skipped, expected, "{report:#?}");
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
    let lib = build_fixture(
        "env_plugins/examples/c_point_mass/point_mass.c",
        "env_plugins/abi/include",
        &dir.path().join("libmaple_env_c_point_mass.so"),
        Build::Plugin,
        &["-lm"],
    );
    let r = Registry::discover_in(None, Some(dir.path().as_os_str()), &[]).unwrap();
    let f = r.host_factory("CPointMass-v0", None, None).unwrap();
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    assert_eq!(
        report.skipped().count(),
        0,
        "the C example implements all of 1.2: {report:#?}"
    );
    assert_eq!(r.plugins()[0].path(), lib);
    assert_eq!(r.plugins()[0].abi(), "1.3");
    let info = f.info();
    assert_eq!(info.state_dim, 4);
    assert_eq!(info.obs_name(2).as_deref(), Some("vx"));
    assert_eq!(
        info.task_param_units,
        [Some("m".to_string()), Some("m".to_string())]
    );
    // Its key=value options reach it and change the MDP; bad ones are refused by the host.
    let damped = r
        .host_factory("CPointMass-v0", Some("damping=5, ctrl_cost=0"), None)
        .unwrap();
    assert_eq!(damped.options(), Some("damping=5,ctrl_cost=0"));
    let plain = episode(&mut *f.make(&[1.0, 0.0]).unwrap(), 1, &[1.0, 1.0]).0;
    let other = episode(&mut *damped.make(&[1.0, 0.0]).unwrap(), 1, &[1.0, 1.0]).0;
    assert_ne!(plain, other, "the options change the dynamics");
    let e = r
        .host_factory("CPointMass-v0", Some("damping=6"), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("option damping=\"6\": expected real in [0, 5]"),
        "{e}"
    );
    let report = check_env(&damped, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
}

#[test]
fn a_1_0_plugin_still_loads_and_runs() {
    // The C example as it was under ABI 1.0, compiled against the frozen 1.0 header.
    let dir = tempfile::tempdir().unwrap();
    let out = build_fixture(
        "env_plugins/fixtures/abi_1_0/point_mass_1_0.c",
        "env_plugins/fixtures/abi_1_0",
        &dir.path().join("pm10.so"),
        Build::Plugin,
        &["-lm"],
    );
    let mut r = Registry::new();
    r.add_path(&out).expect("a 1.0 plugin loads");
    let p = &r.plugins()[0];
    assert_eq!((p.abi_minor(), p.abi()), (0, "1.0".to_string()));
    let f = r.host_factory("CPointMass10-v0", None, None).unwrap();
    assert_eq!(*f.info(), maple_env_host::EnvInfo::abi_1_0(2));
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    // What 1.0 cannot declare is skipped, not passed.
    let skipped: Vec<&str> = report.skipped().map(|c| c.name).collect();
    assert_eq!(
        skipped,
        [
            "obs_layout",
            "task_param_units",
            "options_declared",
            "state_round_trip",
            "set_state_then_step",
            "render_frames",
            "render_keeps_trajectory"
        ]
    );
    // State access is refused by the host, not passed to the plugin.
    let mut env = f.make_host_env(&[1.0, 0.0]).unwrap();
    let mut obs = [0.0; 4];
    env.reset(0, &mut obs).unwrap();
    let e = env.get_state(&mut [0.0; 4]).unwrap_err().to_string();
    assert!(e.contains("offers no state access"), "{e}");
    // Its episodes equal those of the 1.1 example (same MDP, defaults).
    let dir11 = tempfile::tempdir().unwrap();
    build_fixture(
        "env_plugins/examples/c_point_mass/point_mass.c",
        "env_plugins/abi/include",
        &dir11.path().join("libmaple_env_c_point_mass.so"),
        Build::Plugin,
        &["-lm"],
    );
    let r11 = Registry::discover_in(None, Some(dir11.path().as_os_str()), &[]).unwrap();
    let a = episode(&mut *f.make(&[0.3, -0.4]).unwrap(), 5, &[0.2, 0.7]).0;
    let b = episode(
        &mut *r11
            .factory("CPointMass-v0")
            .unwrap()
            .make(&[0.3, -0.4])
            .unwrap(),
        5,
        &[0.2, 0.7],
    )
    .0;
    assert_eq!(a, b);
}

#[test]
fn the_host_enforces_the_episode_rules_before_the_plugin_sees_a_call() {
    let r = toy();
    let f = r.host_factory("Pendulum-v0", None, None).unwrap();
    let mut env = f.make_host_env(&[1.0, 1.0]).unwrap();
    let (mut obs, mut state) = ([0.0; 3], [0.0; 2]);
    let msg = |e: EnvError| e.to_string();
    // Before reset: step, get_state and set_state are refused.
    assert!(msg(env.step(&[0.0], &mut obs, &mut []).unwrap_err()).contains("call reset first"));
    assert!(msg(env.get_state(&mut state).unwrap_err()).contains("without an episode"));
    assert!(msg(env.set_state(&state, &mut obs).unwrap_err()).contains("without an episode"));
    env.reset(4, &mut obs).unwrap();
    // Wrong lengths and NaN are refused.
    assert!(
        msg(env.step(&[0.0, 0.0], &mut obs, &mut []).unwrap_err())
            .contains("action buffer has 2 values, the env declares 1")
    );
    assert!(msg(env.get_state(&mut [0.0; 3]).unwrap_err()).contains("state buffer has 3 values"));
    assert!(
        msg(env.set_state(&[f64::NAN, 0.0], &mut obs).unwrap_err())
            .contains("state[0] = NaN is not finite")
    );
    // The host truncates at the limit; a step after it is refused with the step count.
    let mut n = 0;
    while !env.step(&[0.1], &mut obs, &mut []).unwrap().done() {
        n += 1;
    }
    assert_eq!(n + 1, 200);
    assert!(
        msg(env.step(&[0.1], &mut obs, &mut []).unwrap_err()).contains("after the episode ended")
    );
    // The state can still be read; set_state continues the episode (Gymnasium keeps the
    // TimeLimit count, so the next step is truncated again).
    env.get_state(&mut state).unwrap();
    env.set_state(&[0.5, 0.0], &mut obs).unwrap();
    assert_eq!(obs, [0.5f64.cos(), 0.5f64.sin(), 0.0]);
    let st = env.step(&[0.0], &mut obs, &mut []).unwrap();
    assert!(st.truncated, "the step count is kept across set_state");
    // The plugin refuses a state out of its domain, as its own error.
    env.reset(4, &mut obs).unwrap();
    let e = msg(env.set_state(&[0.0, 100.0], &mut obs).unwrap_err());
    assert!(e.contains("theta_dot 100 is outside"), "{e}");
    // Options with a NUL are refused before create.
    let e = r
        .host_factory("PointGoal-v0", Some("work=1\0"), None)
        .unwrap_err();
    assert!(
        matches!(e, HostError::OptionsNul { .. } | HostError::Options { .. }),
        "{e}"
    );
}

#[test]
fn the_checker_reports_skip_for_what_it_cannot_exercise() {
    let r = toy();
    // A step limit beyond the checker's budget: truncation is skipped, not passed.
    let f = r.host_factory("PointGoal-v0", None, None).unwrap();
    let config = CheckConfig {
        max_steps: 10,
        ..CheckConfig::default()
    };
    let report = check_env(&f, &config);
    let t = report
        .checks
        .iter()
        .find(|c| c.name == "truncation_at_limit")
        .unwrap();
    assert_eq!(t.status, maple_env_host::Status::Skip, "{t:?}");
    assert!(report.passed(), "a skip is not a failure");
    // --task: the episodes run on the given task.
    let config = CheckConfig {
        task: Some(vec![3.0]),
        ..CheckConfig::default()
    };
    assert!(check_env(&f, &config).passed());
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
    let short = format!(
        "table_size {} is smaller than sizeof(MapleEnvPlugin) = {table} of ABI 1.3",
        maple_env_abi::TABLE_SIZE_1_0
    );
    let short_1_2 = format!(
        "table_size {} is smaller than sizeof(MapleEnvPlugin) = {table} of ABI 1.3",
        maple_env_abi::TABLE_SIZE_1_1
    );
    let short_1_3 = format!(
        "table_size {} is smaller than sizeof(MapleEnvPlugin) = {table} of ABI 1.3",
        maple_env_abi::TABLE_SIZE_1_2
    );
    let render_size = format!(
        "render_info_size {} differs from the host's {}",
        size_of::<maple_env_abi::MapleRenderInfo>() + 8,
        size_of::<maple_env_abi::MapleRenderInfo>()
    );
    let info_size = format!(
        "env_info_size {} differs from the host's {}",
        size_of::<maple_env_abi::MapleEnvInfo>() + 8,
        size_of::<maple_env_abi::MapleEnvInfo>()
    );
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
        ("MINOR_SHORT", short.as_str()),
        (
            "HALF_STATE",
            "get_state and set_state must both be set or both be NULL",
        ),
        (
            "STATE_NO_FNS",
            "declares state_dim 2 but get_state/set_state are NULL",
        ),
        (
            "RANGE_OUTSIDE",
            "obs range `x` [0, 2) is empty or exceeds obs_dim 1",
        ),
        ("RANGE_OVERLAP", "obs ranges `y` and `x` overlap"),
        (
            "OPTION_FORMAT",
            "options_format 7 is not a MAPLE_OPTIONS_* value",
        ),
        (
            "OPTION_BOUNDS",
            "option `gain`: bounds [2, 1] are not finite",
        ),
        ("INFO_SIZE", info_size.as_str()),
        ("MINOR2_SHORT", short_1_2.as_str()),
        ("MINOR3_SHORT", short_1_3.as_str()),
        (
            "RENDER_NO_FN",
            "env `BadTable-v0` declares cameras but render is NULL",
        ),
        ("RENDER_INFO_SIZE", render_size.as_str()),
        (
            "RENDER_BAD_SIZE",
            "render default size 800x600 is not within 1x1 ..= 640x480",
        ),
    ];
    for (variant, problem) in cases {
        let lib = build_fixture(
            "env_plugins/fixtures/bad_tables.c",
            "env_plugins/abi/include",
            &dir.path().join(format!("bad_{variant}.so")),
            Build::Plugin,
            &[&format!("-DVARIANT={variant}"), "-lm"],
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
    build_fixture(
        "env_plugins/fixtures/bad_tables.c",
        "env_plugins/abi/include",
        &dir.path().join("bad_major.so"),
        Build::Plugin,
        &["-DVARIANT=WRONG_MAJOR", "-lm"],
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

#[test]
fn the_1_0_table_is_a_prefix_of_the_1_1_table() {
    // sizeof(MapleEnvPlugin) of the frozen 1.0 header is where the 1.1 fields start.
    let out = print_from_header(
        "env_plugins/fixtures/abi_1_0",
        "\"%zu %zu\", sizeof(MapleEnvPlugin), offsetof(MapleEnvPlugin, last_error)",
    );
    let expected = format!(
        "{} {}",
        maple_env_abi::TABLE_SIZE_1_0,
        std::mem::offset_of!(maple_env_abi::MapleEnvPlugin, last_error)
    );
    assert_eq!(out, expected);
}

#[test]
fn a_1_1_plugin_still_loads_and_runs_in_a_1_2_host() {
    // The C example compiled against the frozen 1.1 header: a real 1.1 table.
    let dir = tempfile::tempdir().unwrap();
    let lib = build_fixture(
        "env_plugins/examples/c_point_mass/point_mass.c",
        "env_plugins/fixtures/abi_1_1",
        &dir.path().join("pm11.so"),
        Build::Plugin,
        &["-lm", "-ldl"],
    );
    let mut r = Registry::new();
    r.add_path(&lib).expect("a 1.1 plugin loads");
    let p = &r.plugins()[0];
    assert_eq!((p.abi_minor(), p.abi()), (1, "1.1".to_string()));
    let f = r.host_factory("CPointMass-v0", None, None).unwrap();
    assert_eq!(f.info().render, None);
    assert!(f.info().state_dim > 0, "its 1.1 declarations are read");
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    let skipped: Vec<&str> = report.skipped().map(|c| c.name).collect();
    assert_eq!(skipped, ["render_frames", "render_keeps_trajectory"]);
    // render is refused by the host, never passed to the plugin.
    let mut env = f.make_host_env(&defaults(f.spec())).unwrap();
    let mut obs = vec![0.0; f.spec().obs_dim];
    env.reset(0, &mut obs).unwrap();
    let e = env.render(0, 8, 8, &mut [0; 192]).unwrap_err().to_string();
    assert!(e.contains("this env does not render"), "{e}");
}

fn defaults(spec: &EnvSpec) -> Vec<f64> {
    spec.task_params.iter().map(|p| p.default_value).collect()
}

#[test]
fn a_1_1_host_runs_a_1_2_plugin() {
    // A host built against the frozen 1.1 header drives the toy plugin (1.2,
    // which renders) through the 1.1 prefix of its table: the same episode
    // and state as this 1.2 host gets.
    let dir = tempfile::tempdir().unwrap();
    let host = build_fixture(
        "env_plugins/fixtures/abi_1_1/host_1_1.c",
        "env_plugins/fixtures/abi_1_1",
        &dir.path().join("host_1_1"),
        Build::Program,
        &["-lm", "-ldl"],
    );
    let out = Command::new(&host)
        .arg(toy_lib())
        .arg("0.5")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("minor 3"));
    let old: Vec<Vec<f64>> = lines
        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect();
    let r = toy();
    let f = r.host_factory("PointGoal-v0", None, None).unwrap();
    assert!(f.info().render.is_some(), "the toy plugin renders (1.2)");
    let mut env = f.make_host_env(&[0.5]).unwrap();
    let mut obs = vec![0.0; 2];
    env.reset(3, &mut obs).unwrap();
    let mut ours = vec![obs.clone()];
    for _ in 0..5 {
        env.step(&[0.5, 0.5], &mut obs, &mut []).unwrap();
        ours.push(obs.clone());
    }
    let mut state = vec![0.0; env.state_dim()];
    env.get_state(&mut state).unwrap();
    ours.push(state);
    assert_eq!(old, ours);
}

#[test]
fn the_1_1_table_is_a_prefix_of_the_1_2_table() {
    let out = print_from_header(
        "env_plugins/fixtures/abi_1_1",
        "\"%zu %zu %zu\", sizeof(MapleEnvPlugin), offsetof(MapleEnvPlugin, set_state), sizeof(MapleEnvInfo)",
    );
    let expected = format!(
        "{} {} {}",
        maple_env_abi::TABLE_SIZE_1_1,
        std::mem::offset_of!(maple_env_abi::MapleEnvPlugin, set_state),
        size_of::<maple_env_abi::MapleEnvInfo>()
    );
    assert_eq!(out, expected);
}

#[test]
fn the_toy_point_goal_renders_and_passes_the_render_checks() {
    let r = toy();
    let f = r.host_factory("PointGoal-v0", None, None).unwrap();
    let info = f.info().render.clone().unwrap();
    assert_eq!(info.cameras, ["top"]);
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    assert_eq!(report.skipped().count(), 0, "{report:#?}");
    let mut env = f.make_host_env(&[0.0]).unwrap();
    let mut obs = vec![0.0; 2];
    env.reset(0, &mut obs).unwrap();
    // The host checks camera, size and buffer length before the plugin sees them.
    for (cam, w, h, len, what) in [
        (1, 8, 8, 192, "camera 1 does not exist"),
        (0, 0, 8, 0, "frame 0x8 is outside"),
        (
            0,
            513,
            8,
            513 * 24,
            "frame 513x8 is outside 1x1 ..= 512x512",
        ),
        (0, 8, 8, 191, "needs 192 bytes, the buffer has 191"),
    ] {
        let e = env
            .render(cam, w, h, &mut vec![0; len])
            .unwrap_err()
            .to_string();
        assert!(e.contains(what), "{what}: {e}");
    }
    // A refused frame leaves the episode running.
    env.step(&[1.0, 0.0], &mut obs, &mut []).unwrap();
    // Pendulum-v0 does not render.
    let p = r.host_factory("Pendulum-v0", None, None).unwrap();
    assert!(p.info().render.is_none());
}

/// Compiles the ABI 1.3 report fixture (`fixtures/task_report.c`) against
/// `include` (a header folder of the repository) with `-DREPORT=<variant>`.
fn compile_report(dir: &Path, include: &str, variant: Option<&str>) -> PathBuf {
    let define = variant.map(|v| format!("-DREPORT={v}"));
    build_fixture(
        "env_plugins/fixtures/task_report.c",
        include,
        &dir.join(format!("report_{}.so", variant.unwrap_or("good"))),
        Build::Plugin,
        &define.iter().map(String::as_str).collect::<Vec<_>>(),
    )
}

/// Issue 24, item 6: a 1.3 plugin of opaque options says what they define;
/// the host asks once and uses its report as the spec (names, bounds, the
/// plugin's defaults), checks every task against it and refuses options the
/// plugin refuses before any create. Before 1.3 the spec stayed the declared
/// one (1 parameter, default 0.5) and only finiteness was checked.
#[test]
fn issue_24_a_1_3_plugin_reports_the_task_parameters_its_options_define() {
    let dir = tempfile::tempdir().unwrap();
    let lib = compile_report(dir.path(), "env_plugins/abi/include", None);
    let mut r = Registry::new();
    r.add_path(&lib).unwrap();
    let p = &r.plugins()[0];
    assert_eq!(p.abi(), "1.3");
    assert!(p.reports_task_params());
    let f = r.host_factory("CReport-v0", Some("3"), None).unwrap();
    assert!(f.spec_is_exact());
    let params: Vec<(&str, f64, f64, f64)> = f
        .spec()
        .task_params
        .iter()
        .map(|t| (t.name.as_str(), t.low, t.high, t.default_value))
        .collect();
    assert_eq!(
        params,
        [
            ("p0", 0.0, 1.0, 0.25),
            ("p1", 0.0, 1.0, 0.25),
            ("p2", 0.0, 1.0, 0.25)
        ]
    );
    assert_eq!(f.info().task_param_units, [None, None, None]);
    f.make_host_env(&[0.25; 3]).unwrap();
    let e = f.make_host_env(&[0.25; 2]).err().unwrap().to_string();
    assert!(
        e.contains("CReport-v0 takes 3 task parameters (p0, p1, p2), got 2"),
        "{e}"
    );
    let e = f
        .make_host_env(&[0.25, 2.0, 0.25])
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`p1` = 2 is outside [0, 1]"), "{e}");
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    let create_low = report
        .checks
        .iter()
        .find(|c| c.name == "create_low")
        .unwrap();
    assert_eq!(
        create_low.status,
        maple_env_host::Status::Pass,
        "{create_low:?}"
    );
    // More parameters than the host's first buffer (64): asked again with room.
    let f = r.host_factory("CReport-v0", Some("100"), None).unwrap();
    assert_eq!(f.spec().task_params.len(), 100);
    assert_eq!(f.spec().task_params[99].name, "p99");
    // Options the plugin refuses are refused when the factory is made, with its message.
    let e = r
        .host_factory("CReport-v0", Some("lots"), None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("env `CReport-v0`: options refused")
            && e.contains("options must be a count in 1..=200"),
        "{e}"
    );
    // An override is checked against the report: other names are refused.
    let mut o = r
        .host_factory("CReport-v0", None, None)
        .unwrap()
        .spec()
        .clone();
    o.task_params[0].name = "speed".into();
    let e = r
        .host_factory("CReport-v0", Some("1"), Some(o))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("task parameters [\"speed\"] differ from the plugin's [\"p0\"]"),
        "{e}"
    );
}

/// Issue 24, item 6: what a plugin reports is checked like its static table;
/// each broken report is refused with the file, the env and the problem.
#[test]
fn issue_24_a_report_that_breaks_the_rules_is_refused_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    for (variant, problem) in [
        (
            "NAN_LOW",
            "task parameter `p0`: bounds [NaN, 1] with default 0.25 are not finite with low <= default <= high",
        ),
        (
            "ORDER",
            "task parameter `p0`: bounds [2, 1] with default 0.25 are not finite",
        ),
        ("DEFAULT_OUT", "bounds [0, 1] with default 3 are not finite"),
        ("DUP", "task parameter #1: name \"p\" is empty or repeated"),
        ("NO_NUL", "is not NUL-terminated within 64 bytes"),
        (
            "GROWS",
            "reported 100 task parameters, then 101 for the same options",
        ),
        (
            "NO_COUNT",
            "reports 4294967295 task parameters (limit 65536",
        ),
    ] {
        let lib = compile_report(dir.path(), "env_plugins/abi/include", Some(variant));
        let mut r = Registry::new();
        r.add_path(&lib).unwrap();
        let options = if variant == "GROWS" { "100" } else { "2" };
        let e = r
            .host_factory("CReport-v0", Some(options), None)
            .unwrap_err()
            .to_string();
        let head = format!(
            "plugin {}: env `CReport-v0`: report_task_params: ",
            lib.display()
        );
        assert!(
            e.starts_with(&head) && e.contains(problem),
            "{variant}: {e}"
        );
        // Without options the report is not asked: the static table stands.
        r.host_factory("CReport-v0", None, None).unwrap();
    }
    let lib = compile_report(dir.path(), "env_plugins/abi/include", Some("SIZE"));
    let e = Registry::load(&lib).unwrap_err().to_string();
    assert!(
        e.contains("task_report_size 96 differs from the host's 88"),
        "{e}"
    );
}

/// Issue 24, item 6: 1.2 plugins keep loading and working in a 1.3 host: the
/// C example compiled against the frozen 1.2 header passes the checker, and
/// a 1.2 plugin of opaque options keeps the host-override path (the spec is
/// the override's; without one only finiteness is checked, as before).
#[test]
fn issue_24_a_1_2_plugin_still_loads_and_runs_in_a_1_3_host() {
    let dir = tempfile::tempdir().unwrap();
    let out = build_fixture(
        "env_plugins/examples/c_point_mass/point_mass.c",
        "env_plugins/fixtures/abi_1_2",
        &dir.path().join("pm12.so"),
        Build::Plugin,
        &["-lm"],
    );
    let mut r = Registry::new();
    r.add_path(&out).unwrap();
    let p = &r.plugins()[0];
    assert_eq!((p.abi_minor(), p.abi()), (2, "1.2".to_string()));
    assert!(!p.reports_task_params());
    let f = r.host_factory("CPointMass-v0", None, None).unwrap();
    assert!(f.info().render.is_some(), "its 1.2 declarations are read");
    let report = check_env(&f, &CheckConfig::default());
    assert!(report.passed(), "{report:#?}");
    assert_eq!(report.skipped().count(), 0, "{report:#?}");

    let lib = compile_report(dir.path(), "env_plugins/fixtures/abi_1_2", None);
    let mut r = Registry::new();
    r.add_path(&lib).unwrap();
    assert!(!r.plugins()[0].reports_task_params());
    let f = r.host_factory("CReport-v0", Some("2"), None).unwrap();
    assert!(!f.spec_is_exact());
    assert_eq!(f.spec().task_params.len(), 1, "the declared spec stays");
    f.make_host_env(&[0.25, 0.25]).unwrap();
    let mut o = f.spec().clone();
    o.task_params = ["a", "b"]
        .map(|n| maple_core::env::TaskParamSpec {
            name: n.into(),
            low: 0.0,
            high: 1.0,
            default_value: 0.0,
        })
        .to_vec();
    let f = r.host_factory("CReport-v0", Some("2"), Some(o)).unwrap();
    assert!(f.spec_is_exact());
    assert_eq!(defaults(f.spec()), [0.0, 0.0]);
    f.make_host_env(&[0.0, 1.0]).unwrap();
}

#[test]
fn the_1_2_table_is_a_prefix_of_the_1_3_table() {
    let out = print_from_header(
        "env_plugins/fixtures/abi_1_2",
        "\"%zu\", sizeof(MapleEnvPlugin)",
    );
    assert_eq!(out, maple_env_abi::TABLE_SIZE_1_2.to_string());
}
