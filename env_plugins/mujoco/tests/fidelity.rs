//! Replays Gymnasium 1.4.0 / MuJoCo 3.17.0 trajectories (tests/fixtures, recorded by
//! scripts/record_gymnasium_fixtures.py) through the rlib: from the recorded post-reset state,
//! the recorded actions must give the recorded observations, rewards, reward terms and
//! terminated flags, to 1e-6 relative (absolute floor 1e-9), for the default model and one
//! varied task per env.

use maple_env_mujoco::{EnvKind, MujocoEnv};
use serde_json::Value;

const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// Worst deviation so far: max over values of |got - want| / max(|want|, ABS / REL).
#[derive(Default)]
struct Dev {
    worst: f64,
    at: String,
}

impl Dev {
    fn check(&mut self, got: f64, want: f64, what: impl Fn() -> String) {
        let ok = (got - want).abs() <= REL * want.abs() + ABS;
        let rel = (got - want).abs() / want.abs().max(ABS / REL);
        if rel > self.worst {
            self.worst = rel;
            self.at = what();
        }
        assert!(ok, "{}: got {got}, Gymnasium {want}", what());
    }
}

fn replay(kind: EnvKind, variant: &str) -> f64 {
    let path = format!(
        "{}/tests/fixtures/{}_{variant}.json",
        env!("CARGO_MANIFEST_DIR"),
        kind.id()
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let fx: Value = serde_json::from_str(&text).expect("fixture JSON");
    assert_eq!(fx["env_id"], kind.id());

    let mut env = if variant == "default" {
        MujocoEnv::new(kind).expect("create")
    } else {
        let given = fx["task_params"].as_object().expect("task_params");
        let values: Vec<f64> = kind
            .default_task_params()
            .iter()
            .map(|p| {
                given
                    .get(&p.name)
                    .and_then(Value::as_f64)
                    .or(p.default)
                    .expect("value")
            })
            .collect();
        MujocoEnv::with_task(kind, &values, None).expect("create varied task")
    };
    // Joint ranges: the same compiled numbers as Gymnasium's model.
    for (name, range) in fx["jnt_range_rad"].as_object().expect("ranges") {
        let id = env
            .model()
            .name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_JOINT, name)
            .expect("joint");
        assert_eq!(
            env.model().jnt_range()[id].to_vec(),
            floats(range),
            "{variant}: jnt_range of {name}"
        );
    }

    let mut dev = Dev::default();
    env.set_state(&floats(&fx["qpos"]), &floats(&fx["qvel"]))
        .expect("set_state");
    let mut obs = vec![0.0; kind.obs_dim()];
    env.observe(&mut obs).expect("observe");
    for (i, (&g, w)) in obs.iter().zip(floats(&fx["reset_obs"])).enumerate() {
        dev.check(g, w, || format!("{variant} reset obs[{i}]"));
    }
    let names = kind.reward_terms();
    let want_terms: Vec<Vec<f64>> = names
        .iter()
        .map(|n| floats(&fx["reward_terms"][*n]))
        .collect();
    let mut terms = vec![0.0; names.len()];
    let actions = fx["actions"].as_array().expect("actions");
    assert!(actions.len() >= 200);
    for (t, a) in actions.iter().enumerate() {
        let out = env
            .step(&floats(a), &mut obs, &mut terms)
            .unwrap_or_else(|e| panic!("step {t}: {e}"));
        for (i, (&g, w)) in obs.iter().zip(floats(&fx["obs"][t])).enumerate() {
            dev.check(g, w, || format!("{variant} step {t} obs[{i}]"));
        }
        dev.check(
            out.reward,
            fx["rewards"][t].as_f64().expect("reward"),
            || format!("{variant} step {t} reward"),
        );
        for (k, n) in names.iter().enumerate() {
            dev.check(terms[k], want_terms[k][t], || {
                format!("{variant} step {t} {n}")
            });
        }
        assert_eq!(
            out.terminated,
            fx["terminated"][t].as_bool().expect("bool"),
            "{variant} step {t} terminated"
        );
    }
    println!(
        "{} {variant}: {} steps, max relative deviation {:.3e} at {}",
        kind.id(),
        actions.len(),
        dev.worst,
        dev.at
    );
    dev.worst
}

fn both(kind: EnvKind) {
    replay(kind, "default");
    replay(kind, "varied");
}

#[test]
fn swimmer_matches_gymnasium() {
    both(EnvKind::Swimmer);
}

#[test]
fn half_cheetah_matches_gymnasium() {
    both(EnvKind::HalfCheetah);
}

#[test]
fn walker2d_matches_gymnasium() {
    both(EnvKind::Walker2d);
}

#[test]
fn ant_matches_gymnasium() {
    both(EnvKind::Ant);
}

#[test]
fn humanoid_matches_gymnasium() {
    both(EnvKind::Humanoid);
}

#[test]
fn humanoid_standup_matches_gymnasium() {
    both(EnvKind::HumanoidStandup);
}
