//! maple-trpo end to end: learning on a tiny env, thread-count determinism,
//! exact resume, and (ignored, release) the time of one iteration.

use maple_core::env::{Env, EnvError, EnvFactory, EnvSpec, Step, TaskParamSpec};
use maple_core::episode::{Batch, Episode};
use maple_core::policy::{Policy, PolicyArch};
use maple_core::problem::{PolicyProblem, PolicyProblemConfig};
use maple_core::runner::{Task, TaskSet};
use maple_core::search::{
    Budget, Executor, Optimizer, Problem, SearchError, SearchResult, TrajectorySource,
};
use maple_core::seed;
use maple_trpo::{Trpo, TrpoConfig};
use rand::Rng as _;
use std::sync::Arc;

/// A point on a line that should reach its task's goal `g`: `x ← x + 0.25·clip(a)`,
/// reward `−|x − g|`, 20 steps (truncated), terminated if it leaves [−3, 3].
/// Observations: `obs_dim` copies of `x` (one is enough to learn; more only cost).
struct Point {
    spec: EnvSpec,
    goal: f64,
    x: f64,
}

struct PointFactory {
    spec: EnvSpec,
}

impl PointFactory {
    fn new(obs_dim: usize, act_dim: usize, steps: u32) -> Self {
        Self {
            spec: EnvSpec {
                id: "TestPoint-v0".into(),
                description: "1-D point to its goal".into(),
                obs_dim,
                act_dim,
                act_low: vec![-1.0; act_dim],
                act_high: vec![1.0; act_dim],
                task_params: vec![TaskParamSpec {
                    name: "goal".into(),
                    low: -0.5,
                    high: 0.5,
                    default_value: 0.0,
                }],
                reward_terms: vec![],
                max_episode_steps: steps,
            },
        }
    }
}

impl EnvFactory for PointFactory {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn make(&self, task: &[f64]) -> Result<Box<dyn Env>, EnvError> {
        Ok(Box::new(Point {
            spec: self.spec.clone(),
            goal: task[0],
            x: 0.0,
        }))
    }
}

impl Env for Point {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) -> Result<(), EnvError> {
        self.x = seed::rng(seed, "x0", 0).random_range(-1.5..1.5);
        obs.fill(self.x);
        Ok(())
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64], _: &mut [f64]) -> Result<Step, EnvError> {
        self.x += 0.25 * action[0].clamp(-1.0, 1.0);
        obs.fill(self.x);
        Ok(Step {
            reward: -(self.x - self.goal).abs(),
            terminated: self.x.abs() > 3.0,
            truncated: false, // the rollout enforces the spec's time limit
        })
    }
}

/// Two tasks (goals ∓0.4), the goal as the task feature.
fn problem(arch: PolicyArch, seed_: u64) -> PolicyProblem {
    let factory = Arc::new(PointFactory::new(1, 1, 20));
    let tasks = [-0.4, 0.4]
        .iter()
        .map(|&g| Task {
            params: vec![g],
            feature: vec![g],
        })
        .collect();
    let policy = Policy::new(arch, 1, 1, 1);
    let initial = vec![0.0; policy.n_params()];
    PolicyProblem::new(
        Arc::new(TaskSet::new(factory, tasks)),
        policy,
        initial,
        PolicyProblemConfig::default(),
        seed_,
    )
}

fn config() -> TrpoConfig {
    TrpoConfig {
        steps_per_iteration: 1000,
        ..TrpoConfig::default()
    }
}

fn mlp16() -> PolicyArch {
    PolicyArch::Mlp {
        hidden: vec![16, 16],
    }
}

fn run(iterations: u64, seed_: u64) -> (SearchResult, Trpo) {
    let mut p = problem(mlp16(), seed_);
    let mut trpo = Trpo::new(config(), seed_).unwrap();
    let r = Executor::new(Budget::iterations(iterations))
        .optimize(&mut trpo, &mut p)
        .unwrap();
    (r, trpo)
}

fn metric(r: &SearchResult, i: usize, name: &str) -> f64 {
    r.history[i]
        .metrics
        .iter()
        .find(|(k, _)| k == name)
        .unwrap()
        .1
}

/// `f` on a rayon pool of `threads` threads.
fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Everything in a run but the wall times.
fn fingerprint(r: &SearchResult) -> Vec<u64> {
    let mut v: Vec<u64> = r.best_params.iter().map(|x| x.to_bits()).collect();
    v.push(r.best_cost.to_bits());
    for h in &r.history {
        v.extend([h.env_steps, h.episodes, h.best_cost.to_bits()]);
        v.extend(h.metrics.iter().map(|(_, x)| x.to_bits()));
    }
    v
}

#[test]
fn learns_to_reach_the_goal() {
    for (arch, iters) in [(mlp16(), 30), (PolicyArch::Linear, 30)] {
        let mut p = problem(arch.clone(), 1);
        let mut trpo = Trpo::new(config(), 1).unwrap();
        let r = Executor::new(Budget::iterations(iters))
            .optimize(&mut trpo, &mut p)
            .unwrap();
        let returns: Vec<f64> = (0..r.history.len())
            .map(|i| metric(&r, i, "charts/mean_return"))
            .collect();
        let first = returns[..3].iter().sum::<f64>() / 3.0;
        let last = returns[returns.len() - 3..].iter().sum::<f64>() / 3.0;
        let std = metric(&r, r.history.len() - 1, "policy/std");
        let eval = p.evaluate_mean_return(&r.best_params).unwrap();
        eprintln!(
            "{}: batch mean return {first:.2} → {last:.2}, σ {std:.3}, deterministic {eval:.2}; returns {:?}",
            arch.name(),
            returns
                .iter()
                .map(|x| (x * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
        assert!(last > first + 4.0, "{}: {first} → {last}", arch.name());
        assert!(std < 1.0, "σ should shrink");
        assert!(eval > last, "the mean policy beats the noisy one");
        for i in 0..r.history.len() {
            assert!(metric(&r, i, "losses/kl") < 0.01);
        }
    }
}

#[test]
fn identical_with_one_and_two_threads() {
    let go = |n| {
        on_threads(n, || {
            let (r, t) = run(5, 3);
            (fingerprint(&r), t.log_std().to_vec())
        })
    };
    let (a, b) = (go(1), go(2));
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

/// The executor fits the critic while it scores the policy (`finish_iter` beside
/// `Problem::score`); that must give what running the steps one after the other
/// gives: the same policy, σ, value losses and scores, on two threads.
#[test]
fn value_fit_beside_the_scoring_episode_changes_nothing() {
    on_threads(2, || {
        let (r, t) = run(4, 8);

        let mut p = problem(mlp16(), 8);
        let mut trpo = Trpo::new(config(), 8).unwrap();
        trpo.init(&mut p).unwrap();
        for (i, h) in r.history.iter().enumerate() {
            let report = trpo.step(&mut p).unwrap();
            p.end_iteration();
            let score = p.score(trpo.current().unwrap(), i as u64 + 1).unwrap();
            assert_eq!(
                score.map(f64::to_bits),
                h.current_cost.map(f64::to_bits),
                "score of iteration {i}"
            );
            let mut by_hand = report.metrics.clone();
            let mut executor = h.metrics.clone();
            by_hand.sort_by(|a, b| a.0.cmp(&b.0));
            executor.sort_by(|a, b| a.0.cmp(&b.0));
            assert_eq!(by_hand, executor, "metrics of iteration {i}");
            assert!(h.metrics.iter().any(|(k, _)| k == "losses/value"));
        }
        assert_eq!(trpo.save_state().unwrap(), t.save_state().unwrap());
    });
}

/// One task, `n_envs` parallel episode slots.
fn single_task_problem(n_envs: usize) -> PolicyProblem {
    let factory = Arc::new(PointFactory::new(1, 1, 20));
    let tasks = vec![Task {
        params: vec![0.4],
        feature: vec![],
    }];
    let policy = Policy::new(PolicyArch::Linear, 1, 0, 1);
    let config = PolicyProblemConfig {
        n_envs,
        ..PolicyProblemConfig::default()
    };
    PolicyProblem::new(
        Arc::new(TaskSet::new(factory, tasks)),
        policy,
        vec![0.1, 0.0],
        config,
        11,
    )
}

#[test]
fn single_task_batch_runs_n_envs_episodes_per_round_on_any_thread_count() {
    let sample = |threads: usize, n_envs: usize| {
        on_threads(threads, || {
            let mut p = single_task_problem(n_envs);
            p.sample(&[0.1, 0.0], &[0.0], 50)
        })
    };
    // 20-step episodes, 50 steps asked: rounds of 2 give 2 rounds (80 steps);
    // rounds of 1 stop after 3 episodes; rounds of 3 after one round.
    let two = sample(1, 2).unwrap();
    assert_eq!(two.episodes.len(), 4);
    assert_eq!(two, sample(2, 2).unwrap(), "same batch on 1 and 2 threads");
    // Episode seeds follow the episode's index, so the slots only group episodes.
    let one = sample(2, 1).unwrap();
    assert_eq!(one.episodes.len(), 3);
    assert_eq!(one.episodes[..], two.episodes[..3]);
    assert_eq!(sample(2, 3).unwrap(), one);
    assert_ne!(
        two.episodes[0], two.episodes[1],
        "slots have their own seeds"
    );
    let err = sample(1, 0).unwrap_err().to_string();
    assert!(err.contains("n_envs"), "{err}");
}

#[test]
fn resumed_run_continues_exactly() {
    let (full, full_trpo) = run(6, 4);

    let mut p = problem(mlp16(), 4);
    let mut trpo = Trpo::new(config(), 4).unwrap();
    let first = Executor::new(Budget::iterations(3))
        .optimize(&mut trpo, &mut p)
        .unwrap();
    // A checkpoint: the optimizer state through JSON text, the problem state.
    let text = serde_json::to_string(&trpo.save_state().unwrap()).unwrap();
    let problem_state = p.state().clone();
    drop((trpo, p));

    let mut p = problem(mlp16(), 4);
    p.restore(problem_state);
    let mut trpo = Trpo::new(config(), 4).unwrap();
    trpo.load_state(serde_json::from_str(&text).unwrap())
        .unwrap();
    let rest = Executor::new(Budget::iterations(6))
        .resume(first.history)
        .optimize(&mut trpo, &mut p)
        .unwrap();

    assert_eq!(rest.history.len(), 6);
    assert_eq!(rest.best_params, full.best_params);
    assert_eq!(rest.best_cost.to_bits(), full.best_cost.to_bits());
    assert_eq!(rest.history[5].metrics, full.history[5].metrics);
    assert_eq!(trpo.log_std(), full_trpo.log_std());
    assert_eq!(trpo.save_state().unwrap(), full_trpo.save_state().unwrap());
}

#[test]
fn warm_start_uses_the_given_parameters() {
    let mut p = problem(PolicyArch::Linear, 5);
    let initial = vec![-0.3, 0.2, 0.1];
    let cfg = TrpoConfig {
        initial: Some(initial.clone()),
        target_kl: 1e-12, // a tiny trust region: the policy stays next to the warm start
        ..config()
    };
    let mut trpo = Trpo::new(cfg, 5).unwrap();
    trpo.init(&mut p).unwrap();
    trpo.next_iter(&mut p).unwrap();
    let moved = trpo
        .solution()
        .unwrap()
        .0
        .iter()
        .zip(&initial)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1e-4, "{moved}");

    let cfg = TrpoConfig {
        initial: Some(vec![0.0; 2]),
        ..config()
    };
    let mut trpo = Trpo::new(cfg, 5).unwrap();
    assert!(matches!(trpo.init(&mut p), Err(SearchError::Config { .. })));
}

/// A fine-tune continues from the trained σ: the first batch is sampled with
/// `initial_log_std`, not `log_std_init` (σ 1), and the optimizer reports the
/// σ it explores with so the trained policy can keep it.
#[test]
fn warm_start_explores_with_the_given_log_std() {
    let mut p = problem(PolicyArch::Linear, 5);
    let cfg = TrpoConfig {
        initial: Some(vec![-0.3, 0.2, 0.1]),
        initial_log_std: Some(vec![-0.8]),
        target_kl: 1e-12, // σ stays where it started
        ..config()
    };
    let mut trpo = Trpo::new(cfg, 5).unwrap();
    trpo.init(&mut p).unwrap();
    assert_eq!(trpo.exploration_log_std(), Some(&[-0.8][..]));
    let report = trpo.next_iter(&mut p).unwrap();
    let std = report
        .metrics
        .iter()
        .find(|(k, _)| k == "policy/std")
        .unwrap()
        .1;
    assert!((std - (-0.8f64).exp()).abs() < 1e-3, "{std}");
    assert_eq!(trpo.exploration_log_std(), Some(trpo.log_std()));

    // Without it, log_std_init; a length other than the actions' is refused
    // at init, a value out of range at construction, naming the key.
    let mut fresh = Trpo::new(config(), 5).unwrap();
    fresh.init(&mut p).unwrap();
    assert_eq!(fresh.exploration_log_std(), Some(&[0.0][..]));
    let two = TrpoConfig {
        initial_log_std: Some(vec![0.0; 2]),
        ..config()
    };
    let err = Trpo::new(two, 5).unwrap().init(&mut p).unwrap_err();
    assert!(err.to_string().contains("initial_log_std"), "{err}");
    let far = TrpoConfig {
        initial_log_std: Some(vec![f64::NAN]),
        ..config()
    };
    let Err(err) = Trpo::new(far, 5) else {
        panic!("a NaN log σ was accepted")
    };
    assert!(err.to_string().contains("initial_log_std"), "{err}");
}

#[test]
fn refuses_problems_without_trajectories() {
    struct BlackBoxOnly;
    impl Problem for BlackBoxOnly {
        fn counts(&self) -> maple_core::search::Counts {
            Default::default()
        }
    }
    let mut trpo = Trpo::new(config(), 0).unwrap();
    assert!(matches!(
        trpo.init(&mut BlackBoxOnly),
        Err(SearchError::MissingCapability {
            optimizer: "trpo",
            ..
        })
    ));
    let mut p = problem(mlp16(), 0);
    assert!(
        trpo.next_iter(&mut p).is_err(),
        "an iteration before init is refused"
    );
    assert!(trpo.solution().is_none());
}

/// The LSTM baseline's shape: both tasks, no task feature, so the goal can
/// only be told from the rewards the policy sees.
fn lstm_problem(seed_: u64) -> PolicyProblem {
    let factory = Arc::new(PointFactory::new(1, 1, 20));
    let tasks = [-0.4, 0.4]
        .iter()
        .map(|&g| Task {
            params: vec![g],
            feature: vec![],
        })
        .collect();
    let policy = Policy::new(PolicyArch::Lstm { hidden: 8 }, 1, 0, 1);
    let initial = vec![0.0; policy.n_params()];
    PolicyProblem::new(
        Arc::new(TaskSet::new(factory, tasks)),
        policy,
        initial,
        PolicyProblemConfig::default(),
        seed_,
    )
}

fn run_lstm(iterations: u64, seed_: u64) -> (SearchResult, Trpo) {
    let mut p = lstm_problem(seed_);
    let mut trpo = Trpo::new(config(), seed_).unwrap();
    let r = Executor::new(Budget::iterations(iterations))
        .optimize(&mut trpo, &mut p)
        .unwrap();
    (r, trpo)
}

#[test]
fn lstm_policy_learns_by_backpropagation_through_time() {
    let (r, _) = run_lstm(12, 1);
    let returns: Vec<f64> = (0..r.history.len())
        .map(|i| metric(&r, i, "charts/mean_return"))
        .collect();
    let first = returns[..3].iter().sum::<f64>() / 3.0;
    let last = returns[returns.len() - 3..].iter().sum::<f64>() / 3.0;
    eprintln!("lstm: batch mean return {first:.2} → {last:.2}; {returns:.1?}");
    assert!(last > first + 4.0, "{first} → {last}");
    let accepted: f64 = (0..r.history.len())
        .map(|i| metric(&r, i, "losses/line_search_success"))
        .sum();
    assert!(
        accepted >= 9.0,
        "the line search accepts most steps: {accepted}"
    );
    for i in 0..r.history.len() {
        assert!(metric(&r, i, "losses/kl") < 0.01);
    }
}

#[test]
fn lstm_runs_are_identical_with_one_and_two_threads_and_resume_exactly() {
    let go = |n| on_threads(n, || fingerprint(&run_lstm(4, 3).0));
    assert_eq!(go(1), go(2));

    let (full, full_trpo) = run_lstm(4, 6);
    let mut p = lstm_problem(6);
    let mut trpo = Trpo::new(config(), 6).unwrap();
    let first = Executor::new(Budget::iterations(2))
        .optimize(&mut trpo, &mut p)
        .unwrap();
    let text = serde_json::to_string(&trpo.save_state().unwrap()).unwrap();
    assert!(text.contains("lstm_hidden"));
    let problem_state = p.state().clone();
    let mut p = lstm_problem(6);
    p.restore(problem_state);
    let mut trpo = Trpo::new(config(), 6).unwrap();
    trpo.load_state(serde_json::from_str(&text).unwrap())
        .unwrap();
    let rest = Executor::new(Budget::iterations(4))
        .resume(first.history)
        .optimize(&mut trpo, &mut p)
        .unwrap();
    assert_eq!(fingerprint(&rest), fingerprint(&full));
    assert_eq!(trpo.save_state().unwrap(), full_trpo.save_state().unwrap());
    // A feed-forward problem refuses the LSTM's state.
    let mut other = problem(mlp16(), 6);
    let mut trpo = Trpo::new(config(), 6).unwrap();
    trpo.load_state(serde_json::from_str(&text).unwrap())
        .unwrap();
    let e = trpo.next_iter(&mut other).unwrap_err().to_string();
    assert!(e.contains("LSTM hidden"), "{e}");
}

/// sb3-contrib's `sub_sampling_factor`: with k = 4 the policy step runs on a
/// quarter of each batch and still learns within the KL bound; its numbers are
/// its own (the option is not ignored), it is the same at any thread count,
/// and settings at k = 1 are written as before the option existed.
#[test]
fn sub_sampled_policy_step_learns_with_other_numbers() {
    let sub = TrpoConfig {
        sub_sampling_factor: 4,
        ..config()
    };
    let go = |threads: usize, c: TrpoConfig| {
        on_threads(threads, || {
            let mut p = problem(mlp16(), 1);
            let mut trpo = Trpo::new(c, 1).unwrap();
            Executor::new(Budget::iterations(30))
                .optimize(&mut trpo, &mut p)
                .unwrap()
        })
    };
    let r = go(2, sub.clone());
    let returns: Vec<f64> = (0..r.history.len())
        .map(|i| metric(&r, i, "charts/mean_return"))
        .collect();
    let first = returns[..3].iter().sum::<f64>() / 3.0;
    let last = returns[returns.len() - 3..].iter().sum::<f64>() / 3.0;
    assert!(last > first + 4.0, "{first} → {last}: {returns:?}");
    for i in 0..r.history.len() {
        assert!(metric(&r, i, "losses/kl") < 0.01);
        // The batch itself is whole: only the policy step sub-samples it.
        assert!(metric(&r, i, "charts/steps") >= 1000.0);
    }
    assert_eq!(fingerprint(&r), fingerprint(&go(1, sub.clone())));
    assert_ne!(fingerprint(&r), fingerprint(&go(2, config())));

    let written = serde_json::to_value(config()).unwrap();
    assert!(written.get("sub_sampling_factor").is_none(), "{written}");
    let written = serde_json::to_value(&sub).unwrap();
    assert_eq!(written["sub_sampling_factor"], 4);
    assert_eq!(serde_json::from_value::<TrpoConfig>(written).unwrap(), sub);
    let zero = TrpoConfig {
        sub_sampling_factor: 0,
        ..config()
    };
    let e = Trpo::new(zero, 1).err().unwrap().to_string();
    assert!(e.contains("sub_sampling_factor"), "{e}");
}

/// The LSTM's gradient runs through whole episodes: sub-sampling its steps is
/// refused with the reason, before any batch is drawn.
#[test]
fn sub_sampling_refuses_the_lstm() {
    let mut p = lstm_problem(1);
    let mut trpo = Trpo::new(
        TrpoConfig {
            sub_sampling_factor: 2,
            ..config()
        },
        1,
    )
    .unwrap();
    let e = Executor::new(Budget::iterations(1))
        .optimize(&mut trpo, &mut p)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("sub_sampling_factor") && e.contains("LSTM"),
        "{e}"
    );
    assert_eq!(p.counts().env_steps, 0, "refused before sampling");
}

/// A source that hands out one fixed synthetic batch: times the update alone.
struct Synthetic {
    policy: Policy,
    batch: Batch,
}

impl TrajectorySource for Synthetic {
    fn policy(&self) -> &Policy {
        &self.policy
    }
    fn sample(&mut self, _: &[f64], _: &[f64], _: usize) -> Result<Batch, SearchError> {
        Ok(self.batch.clone())
    }
    fn evaluate_mean_return(&mut self, _: &[f64]) -> Result<f64, SearchError> {
        Ok(0.0)
    }
}

/// CPU time of this process, every thread (Linux `/proc`, 10 ms ticks; NaN
/// elsewhere): the machine may be shared, so wall time alone overstates the
/// cost; the update runs on the rayon pool, so the caller's thread alone understates it.
fn process_cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the `(comm)`: utime and stime are the 12th and 13th.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// The LSTM update alone on HalfCheetah-v5's shape: 4 episodes of 1,000 steps
/// (a default batch over 2 tasks), RL² input 17 + 6 + 2, 32 hidden units, 6 actions.
/// `cargo test --release -p maple-trpo bench_update_lstm -- --ignored --nocapture`
#[test]
#[ignore = "timing; run in release"]
fn bench_update_lstm_32_halfcheetah_shape_4000_steps() {
    let (obs, act) = (17, 6);
    let policy = Policy::new(PolicyArch::Lstm { hidden: 32 }, obs, 0, act);
    let d = policy.input_dim();
    let mut rng = seed::rng(9, "bench-lstm", 0);
    let mut normal =
        || -> f64 { rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng) };
    let episodes = (0..4)
        .map(|_| Episode {
            task: 0,
            inputs: (0..1000 * d).map(|_| normal()).collect(),
            actions: (0..1000 * act).map(|_| normal()).collect(),
            rewards: (0..1000).map(|_| normal()).collect(),
            terminated: false,
            final_input: (0..d).map(|_| normal()).collect(),
        })
        .collect();
    let mut source = Synthetic {
        policy: policy.clone(),
        batch: Batch {
            input_dim: d,
            act_dim: act,
            episodes,
        },
    };
    let mut trpo = Trpo::new(TrpoConfig::default(), 9).unwrap();
    trpo.initialize(&policy).unwrap();
    trpo.step(&mut source).unwrap(); // warm-up
    let n = 5;
    let (t, cpu) = (std::time::Instant::now(), process_cpu_seconds());
    for _ in 0..n {
        trpo.step(&mut source).unwrap();
    }
    let per = t.elapsed().as_secs_f64() / n as f64;
    let per_cpu = (process_cpu_seconds() - cpu) / n as f64;
    eprintln!(
        "TRPO update, LSTM 32 (input {d}, 6 actions), 4 × 1000 steps (+ value {d}→64→64→1, 15 CG, 10 critic epochs): \
         {:.0} ms/iteration wall, {:.0} ms CPU (all threads, {} rayon threads)",
        per * 1e3,
        per_cpu * 1e3,
        rayon::current_num_threads(),
    );
}

/// `cargo test --release -p maple-trpo -- --ignored --nocapture`
#[test]
#[ignore = "timing; run in release"]
fn bench_iteration_2048_steps_17_64_64_6() {
    let (obs, act) = (17, 6);
    let policy = Policy::new(
        PolicyArch::Mlp {
            hidden: vec![64, 64],
        },
        obs,
        0,
        act,
    );
    let mut rng = seed::rng(9, "bench", 0);
    let mut normal =
        || -> f64 { rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng) };
    let episodes = (0..2)
        .map(|e| Episode {
            task: 0,
            inputs: (0..1024 * obs).map(|_| normal()).collect(),
            actions: (0..1024 * act).map(|_| normal()).collect(),
            rewards: (0..1024).map(|_| normal()).collect(),
            terminated: e == 0,
            final_input: (0..obs).map(|_| normal()).collect(),
        })
        .collect();
    let mut source = Synthetic {
        policy: policy.clone(),
        batch: Batch {
            input_dim: obs,
            act_dim: act,
            episodes,
        },
    };
    let mut trpo = Trpo::new(TrpoConfig::default(), 9).unwrap();
    trpo.initialize(&policy).unwrap();
    trpo.step(&mut source).unwrap(); // warm-up
    let n = 20;
    let (t, cpu) = (std::time::Instant::now(), process_cpu_seconds());
    for _ in 0..n {
        trpo.step(&mut source).unwrap();
    }
    let per = t.elapsed().as_secs_f64() / n as f64;
    let per_cpu = (process_cpu_seconds() - cpu) / n as f64;
    eprintln!(
        "TRPO update, 2048 steps, 17→64→64→6 (+ value 17→64→64→1, 15 CG, 10 critic epochs): \
         {:.1} ms/iteration wall, {:.1} ms CPU (all threads, {} rayon threads); {:.1} s CPU per 1M steps",
        per * 1e3,
        per_cpu * 1e3,
        rayon::current_num_threads(),
        per_cpu * 1e6 / 2048.0
    );

    // A whole iteration through PolicyProblem on a cheap 17-d env (sampling included).
    let factory = Arc::new(PointFactory::new(obs, act, 1000));
    let tasks = Arc::new(TaskSet::new(
        factory,
        vec![Task {
            params: vec![0.0],
            feature: vec![],
        }],
    ));
    let mut p = PolicyProblem::new(
        tasks,
        policy.clone(),
        vec![0.0; policy.n_params()],
        PolicyProblemConfig::default(),
        9,
    );
    let mut trpo = Trpo::new(TrpoConfig::default(), 9).unwrap();
    let t = std::time::Instant::now();
    let r = Executor::new(Budget::iterations(5))
        .optimize(&mut trpo, &mut p)
        .unwrap();
    let per = t.elapsed().as_secs_f64() / 5.0;
    eprintln!(
        "whole iteration with sampling (3 × 1000-step episodes, cheap env, {} threads): {:.1} ms/iteration, {:.0} steps/iteration",
        rayon::current_num_threads(),
        per * 1e3,
        r.counts.env_steps as f64 / 5.0
    );
}
