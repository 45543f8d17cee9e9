//! MAPLE step 7: the meta-policy, made of what steps 1-6 produced, and its file.
//!
//! π_meta(s, f) = π_{Ψ(f)}(s, f): the [`Method`] (hence its [`Feature`]), the
//! training tasks, the [`Grouping`] (methods with groups), the
//! [`GroupClassifier`] Ψ, the sub-policies and the prototypes (reward-vector
//! feature). Which sub-policy runs on an unseen task is
//! [`MetaPolicy::assign`]'s answer (in [`super::reuse`]).
//!
//! Its file is framed by [`crate::artifact`]. Versions: this build writes
//! version 2, whose payload is this struct. It also reads version 1 (the
//! method as a string, `groups` and `k` apart, Ψ as an optional forest),
//! converting it on load ([`v1`]) into the same types, so that reuse of a
//! version-1 file gives the numbers it gave before.

use super::{Feature, GroupClassifier, Grouping, Method, Pick, RewardMatrix};
use crate::artifact::{ArtifactError, frame, read_framed, unframe, write_atomic};
use crate::policy::TrainedPolicy;
use crate::task::TaskDistribution;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod v1;

/// What steps 1-6 (or a baseline) produced: the parts [`MetaPolicy::assemble`]
/// makes the meta-policy of, and what the run reports beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Parts {
    /// The training tasks τ_1..τ_m.
    pub train_tasks: Vec<Vec<f64>>,
    /// Step 1: the prototypes (methods with trails; else empty).
    pub prototypes: Vec<TrainedPolicy>,
    /// Step 2: the reward matrix (methods with trails).
    pub reward_matrix: Option<RewardMatrix>,
    /// Steps 3-4: the groups (one for NoGrouping and for the baselines).
    pub grouping: Grouping,
    /// Each training task's feature (empty for a method without one).
    pub features: Vec<Vec<f64>>,
    /// Step 5: Ψ.
    pub classifier: GroupClassifier,
    /// Step 6 (or the baseline's): the policies, in policy order.
    pub policies: Vec<TrainedPolicy>,
    /// The search that made each policy, in policy order, with the number of
    /// training tasks it trained on: the training curve's parts and the
    /// snapshots' searches.
    pub searches: Vec<(String, usize)>,
}

impl Parts {
    /// Env steps of the reward matrix (0 without one).
    pub fn matrix_steps(&self) -> u64 {
        self.reward_matrix.as_ref().map_or(0, |r| r.env_steps)
    }
}

/// What a trained run produced, for reuse (MAPLE.md steps 7-8): π_meta(s, f)
/// = π_{Ψ(f)}(s, f). Which sub-policy runs on an unseen task is
/// [`MetaPolicy::assign`]'s answer (in [`super::reuse`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetaPolicy {
    /// The method trained (its command-line name in the file): what the
    /// sub-policies take beside the observation ([`Method::feature`]) and
    /// how a task's policy is picked ([`Method::pick`]).
    #[serde(with = "method_name")]
    pub method: Method,
    pub env_id: String,
    /// The resolved run config, as written to `config.json`.
    pub config: serde_json::Value,
    /// The distribution the training tasks came from (test tasks are drawn from it too).
    pub distribution: TaskDistribution,
    /// Training task parameters τ_i.
    pub train_tasks: Vec<Vec<f64>>,
    /// Steps 3-4: the training tasks' groups (one group for NoGrouping;
    /// `None` for methods without groups: Single, LSTM, the untrained policy).
    pub grouping: Option<Grouping>,
    /// Step 5: Ψ, from what reuse knows of a task to a sub-policy (a forest
    /// over the feature when K > 1, Neighbor for Single, else one policy).
    pub classifier: GroupClassifier,
    /// Step 6: the sub-policies, one per group (MAPLE), per training task
    /// (Single), or one (LSTM, the untrained policy).
    pub policies: Vec<TrainedPolicy>,
    /// Step 1: the prototypes, kept when the feature is the reward vector
    /// (reuse runs them on an unseen task); empty otherwise.
    pub prototypes: Vec<TrainedPolicy>,
    /// Episodes per prototype when computing a reward vector.
    pub eval_episodes: usize,
}

/// [`Method`] as its command-line name (`maple-p`, …, `none`), the spelling
/// of every version of the file.
mod method_name {
    use super::Method;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(m: &Method, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(m.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Method, D::Error> {
        let name = String::deserialize(d)?;
        Method::from_name(&name)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown method `{name}`")))
    }
}

impl MetaPolicy {
    /// Step 7: the meta-policy of `method` on env `env_id`, made of `parts`:
    /// the grouping for methods with trails only, the prototypes only where
    /// the feature is the reward vector ([`Method::keeps_prototypes`]).
    /// `config` is the resolved run config (as `config.json` holds it),
    /// `eval_episodes` the episodes per prototype of a reward vector.
    pub fn assemble(
        method: Method,
        env_id: String,
        config: serde_json::Value,
        distribution: TaskDistribution,
        eval_episodes: usize,
        parts: &Parts,
    ) -> Self {
        Self {
            method,
            env_id,
            config,
            distribution,
            train_tasks: parts.train_tasks.clone(),
            grouping: method.uses_trails().then(|| parts.grouping.clone()),
            classifier: parts.classifier.clone(),
            policies: parts.policies.clone(),
            prototypes: if method.keeps_prototypes() {
                parts.prototypes.clone()
            } else {
                Vec::new()
            },
            eval_episodes,
        }
    }

    /// Save to `path` (atomically).
    pub fn save(&self, path: &Path) -> Result<(), ArtifactError> {
        let bytes = self.to_bytes(&path.display().to_string())?;
        write_atomic(path, &bytes).map_err(|source| ArtifactError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// The file's bytes: header line, then payload (`path` names the file in
    /// errors). Always version [`VERSION`]; the same meta-policy gives the
    /// same bytes (struct fields in declaration order, floats exact).
    pub fn to_bytes(&self, path: &str) -> Result<Vec<u8>, ArtifactError> {
        let payload = serde_json::to_vec(self).map_err(|e| ArtifactError::Payload {
            path: path.to_string(),
            detail: e.to_string(),
        })?;
        Ok(frame(&payload))
    }

    /// Load from `path`, checking format, version, length, checksum and
    /// every invariant reuse relies on ([`MetaPolicy::check`]). A version-1
    /// file is converted ([`v1::MetaPolicyV1::convert`]) before the checks.
    pub fn load(path: &Path) -> Result<Self, ArtifactError> {
        Self::from_bytes(&read_framed(path)?, &path.display().to_string())
    }

    /// [`MetaPolicy::load`] on bytes already read (`path` names them in errors).
    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<Self, ArtifactError> {
        let (version, payload) = unframe(bytes, path)?;
        let p = path.to_string();
        let unparsed = |e: serde_json::Error| ArtifactError::Payload {
            path: p.clone(),
            detail: e.to_string(),
        };
        let meta: MetaPolicy = if version == 1 {
            serde_json::from_slice::<v1::MetaPolicyV1>(payload)
                .map_err(unparsed)?
                .convert()
                .map_err(|detail| ArtifactError::Inconsistent {
                    path: p.clone(),
                    detail,
                })?
        } else {
            serde_json::from_slice(payload).map_err(unparsed)?
        };
        meta.check()
            .map_err(|detail| ArtifactError::Inconsistent { path: p, detail })?;
        Ok(meta)
    }

    /// Check every invariant reuse relies on, so that a file that parses
    /// cannot make reuse index out of bounds: sizes within [`MAX_DIM`], each
    /// parameter vector as long as its policy needs, each normaliser as wide
    /// as its observations, training tasks of the distribution's dimension,
    /// a grouping exactly for methods with groups (a label per training
    /// task, each below K, a sub-policy per group), prototypes for a
    /// reward-vector feature, and a classifier of the method's kind that
    /// reads what reuse gives it.
    pub fn check(&self) -> Result<(), String> {
        let method = self.method;
        let name = method.name();
        let dim = self.distribution.dim();
        check_distribution(&self.distribution)?;
        if self.policies.is_empty() {
            return Err("the meta-policy holds no policy".into());
        }
        let k = self.k();
        if k == 0 || k > self.policies.len() {
            return Err(format!(
                "K = {k} but the file holds {} policies",
                self.policies.len()
            ));
        }
        for (i, t) in self.train_tasks.iter().enumerate() {
            if t.len() != dim || t.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "training task {i} has {} values (finite expected), the distribution {dim}",
                    t.len()
                ));
            }
        }
        match (&self.grouping, method.uses_trails()) {
            (Some(g), true) => {
                if g.groups.len() != self.train_tasks.len() {
                    return Err(format!(
                        "{} group labels for {} training tasks",
                        g.groups.len(),
                        self.train_tasks.len()
                    ));
                }
                if let Some(bad) = g.groups.iter().find(|&&l| l >= g.k) {
                    return Err(format!("group {bad} is not below K = {}", g.k));
                }
                if g.k != self.policies.len() {
                    return Err(format!(
                        "K = {} but the file holds {} policies (one per group)",
                        g.k,
                        self.policies.len()
                    ));
                }
                if !method.grouped() && g.k != 1 {
                    return Err(format!("{name} keeps one group, the file has K = {}", g.k));
                }
            }
            (None, false) => {}
            (Some(_), false) => return Err(format!("{name} has no groups, the file has some")),
            (None, true) => return Err(format!("{name} groups its tasks, the file has no groups")),
        }
        if !(1..=10_000).contains(&self.eval_episodes) {
            return Err(format!(
                "eval_episodes = {} is outside 1..=10000",
                self.eval_episodes
            ));
        }
        for (what, list) in [("policy", &self.policies), ("prototype", &self.prototypes)] {
            for (i, p) in list.iter().enumerate() {
                p.check().map_err(|e| format!("{what} {i}: {e}"))?;
            }
        }
        let first = &self.policies[0].policy;
        if let Some((i, _)) = self
            .policies
            .iter()
            .chain(&self.prototypes)
            .enumerate()
            .find(|(_, p)| (p.policy.obs_dim, p.policy.act_dim) != (first.obs_dim, first.act_dim))
        {
            return Err(format!(
                "policy {i} is for other observation or action sizes than policy 0"
            ));
        }
        // The feature each policy takes, and what Ψ reads, as reuse computes them.
        let feature = match method.feature() {
            Feature::TaskParams => dim,
            Feature::RewardVector => {
                if self.prototypes.is_empty() {
                    return Err(format!("{name} needs prototypes; the file has none"));
                }
                self.prototypes.len()
            }
            Feature::None => 0,
        };
        if let Some(i) = self
            .policies
            .iter()
            .position(|p| p.policy.feature_dim != feature)
        {
            return Err(format!(
                "policy {i} takes a task feature of {} values, {name} computes {feature}",
                self.policies[i].policy.feature_dim
            ));
        }
        match (method.pick(), &self.classifier) {
            (Pick::NearestTrainingTask, GroupClassifier::Neighbor(tasks)) => {
                if self.train_tasks.len() != self.policies.len() {
                    return Err(format!(
                        "{name} holds {} policies for {} training tasks",
                        self.policies.len(),
                        self.train_tasks.len()
                    ));
                }
                if tasks.len() != self.train_tasks.len()
                    || tasks
                        .iter()
                        .any(|t| t.len() != dim || t.iter().any(|v| !v.is_finite()))
                {
                    return Err(format!(
                        "the neighbour classifier holds {} tasks, {dim} finite values each expected for {} training tasks",
                        tasks.len(),
                        self.train_tasks.len()
                    ));
                }
            }
            (Pick::ByGroup, GroupClassifier::Forest(forest)) if k > 1 => {
                if forest.n_features() != feature {
                    return Err(format!(
                        "the classifier reads {} features, {name} computes {feature}",
                        forest.n_features()
                    ));
                }
                if forest.n_classes() > self.policies.len() {
                    return Err(format!(
                        "the classifier predicts {} groups, the file holds {} policies",
                        forest.n_classes(),
                        self.policies.len()
                    ));
                }
            }
            (Pick::ByGroup, GroupClassifier::One) if k == 1 => {}
            (Pick::TheOnly, GroupClassifier::One) if self.policies.len() == 1 => {}
            (_, c) => {
                return Err(format!(
                    "{name} with K = {k} and {} policies cannot use a classifier of kind `{}`",
                    self.policies.len(),
                    c.kind()
                ));
            }
        }
        Ok(())
    }

    /// Number of groups K (1 for methods without groups).
    pub fn k(&self) -> usize {
        self.grouping.as_ref().map_or(1, |g| g.k)
    }

    /// The group of each training task (empty for methods without groups).
    pub fn groups(&self) -> &[usize] {
        self.grouping.as_ref().map_or(&[], |g| &g.groups)
    }
}

/// A distribution read from a file: bounds finite with low <= high, and every
/// ordered pair inside it (sampling indexes by the pair).
fn check_distribution(d: &TaskDistribution) -> Result<(), String> {
    for p in &d.params {
        if !(p.low.is_finite() && p.high.is_finite() && p.low <= p.high) {
            return Err(format!(
                "task parameter `{}` has bounds [{}, {}]",
                p.name, p.low, p.high
            ));
        }
    }
    if let Some(&(a, b)) = d
        .ordered
        .iter()
        .find(|&&(a, b)| a >= d.dim() || b >= d.dim())
    {
        return Err(format!(
            "ordered pair ({a}, {b}) is outside the {} task parameters",
            d.dim()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::{FORMAT, checksum, frame_version};
    use crate::env::TaskParamSpec;
    use crate::policy::{ObsNormalizer, Policy, PolicyArch};

    fn sample() -> MetaPolicy {
        let policy = Policy::new(PolicyArch::Linear, 2, 1, 2);
        MetaPolicy {
            method: Method::MapleP,
            env_id: "PointGoal-v0".into(),
            config: serde_json::json!({"seed": 1}),
            distribution: TaskDistribution::from_params(vec![TaskParamSpec {
                name: "goal_angle".into(),
                low: 0.0,
                high: 6.0,
                default_value: 0.0,
            }])
            .unwrap(),
            train_tasks: vec![vec![0.5]],
            grouping: Some(Grouping::one(1)),
            classifier: GroupClassifier::One,
            policies: vec![TrainedPolicy {
                params: vec![0.1; policy.n_params()],
                normalizer: ObsNormalizer::new(2, true),
                policy,
                log_std: None,
            }],
            prototypes: vec![],
            eval_episodes: 1,
        }
    }

    #[test]
    fn round_trip_and_every_kind_of_damage_is_named() {
        let dir = tempdir();
        let path = dir.join("meta_policy.json");
        let m = sample();
        m.save(&path).unwrap();
        assert_eq!(MetaPolicy::load(&path).unwrap(), m);

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");

        let mut bad = bytes.clone();
        let last = bad.len() - 3;
        bad[last] = if bad[last] == b'1' { b'2' } else { b'1' };
        std::fs::write(&path, &bad).unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("corrupt"), "{e}");

        let s = String::from_utf8(bytes)
            .unwrap()
            .replacen("\"version\":2", "\"version\":9", 1);
        std::fs::write(&path, s).unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("version 9"), "{e}");

        std::fs::write(&path, "hello").unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("not a maple meta-policy"), "{e}");
    }

    /// Issue 23 (found by the Python battery): a FIFO named meta_policy.json
    /// made `load` wait forever for a writer; a folder gave an OS error.
    #[test]
    fn a_fifo_or_a_folder_is_refused_unread() {
        let dir = tempdir().join("fifo");
        std::fs::create_dir_all(&dir).unwrap();
        let e = MetaPolicy::load(&dir).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        let fifo = dir.join("meta_policy.json");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.map(|s| s.success()).unwrap_or(false) {
            let e = MetaPolicy::load(&fifo).unwrap_err().to_string();
            assert!(e.contains("not a regular file"), "{e}");
        }
    }

    fn tempdir() -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!(
            "maple-artifact-test-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Issue 10: a file edited and re-checksummed (a parameter vector of the
    /// wrong length, a normaliser of the wrong width, a group beyond K, ...)
    /// is refused at load, naming what is wrong, before reuse can index past it.
    /// A named damage to a meta-policy.
    type Edit = (&'static str, fn(&mut MetaPolicy));

    #[test]
    fn issue_10_a_rechecksummed_inconsistent_file_is_refused() {
        let edits: [Edit; 12] = [
            ("parameters", |m| {
                m.policies[0].params.pop();
            }),
            ("normaliser", |m| {
                m.policies[0].normalizer = ObsNormalizer::new(5, true)
            }),
            ("group 3", |m| {
                m.grouping.as_mut().unwrap().groups[0] = 3;
            }),
            ("K = 4", |m| m.grouping.as_mut().unwrap().k = 4),
            ("training task 0", |m| m.train_tasks[0].push(1.0)),
            ("task feature", |m| {
                let p = &mut m.policies[0];
                p.policy.feature_dim = 2;
                p.params = vec![0.1; p.policy.n_params()];
            }),
            ("no policy", |m| m.policies.clear()),
            ("sizes", |m| m.policies[0].policy.obs_dim = usize::MAX / 2),
            ("groups its tasks", |m| m.grouping = None),
            ("kind `neighbor`", |m| {
                m.classifier = GroupClassifier::Neighbor(vec![vec![0.0]])
            }),
            ("single has no groups", |m| m.method = Method::Single),
            ("neighbour classifier holds 2 tasks", |m| {
                m.method = Method::Single;
                m.grouping = None;
                let p = &mut m.policies[0];
                p.policy.feature_dim = 0;
                p.params = vec![0.1; p.policy.n_params()];
                m.classifier = GroupClassifier::Neighbor(vec![vec![0.0]; 2]);
            }),
        ];
        for (needle, edit) in edits {
            let mut m = sample();
            edit(&mut m);
            let bytes = m.to_bytes("f").unwrap();
            let e = MetaPolicy::from_bytes(&bytes, "f").unwrap_err().to_string();
            assert!(
                e.contains("inconsistent") && e.contains(needle),
                "{needle}: {e}"
            );
        }
        let ok = sample().to_bytes("f").unwrap();
        assert_eq!(MetaPolicy::from_bytes(&ok, "f").unwrap(), sample());
    }

    /// A real version-1 file (`maple train` before issue 24: PointGoal-v0,
    /// CMA-ES, 6 training tasks, seed 3) is read into version 2's types as
    /// version 1's reuse saw it, and written back as version 2 to bytes that
    /// load to the same meta-policy. `tests/tests/maple_toy.rs` checks that
    /// reuse on it gives the numbers it gave then.
    #[test]
    fn issue_24_a_version_1_file_loads_converted_and_saves_as_version_2() {
        let maple_r: &[u8] =
            include_bytes!("../../../tests/fixtures/meta_policy_v1/maple-r/meta_policy.json");
        let single: &[u8] =
            include_bytes!("../../../tests/fixtures/meta_policy_v1/single/meta_policy.json");
        for (bytes, method) in [(maple_r, Method::MapleR), (single, Method::Single)] {
            assert!(bytes.starts_with(b"{\"format\":\"maple-meta-policy\",\"version\":1,"));
            let m = MetaPolicy::from_bytes(bytes, "v1.json").unwrap();
            assert_eq!(m.method, method);
            let nl = bytes.iter().position(|b| *b == b'\n').unwrap();
            let old: serde_json::Value = serde_json::from_slice(&bytes[nl + 1..]).unwrap();
            assert_eq!(m.k(), old["k"].as_u64().unwrap() as usize);
            assert_eq!(serde_json::to_value(m.groups()).unwrap(), old["groups"]);
            assert_eq!(serde_json::to_value(&m.policies).unwrap(), old["policies"]);
            assert_eq!(
                serde_json::to_value(&m.prototypes).unwrap(),
                old["prototypes"]
            );
            match (method, &m.classifier) {
                (Method::MapleR, GroupClassifier::Forest(f)) => {
                    assert!(m.k() > 1);
                    assert_eq!(serde_json::to_value(f).unwrap(), old["classifier"]);
                    assert_eq!(m.prototypes.len(), 6);
                }
                (Method::Single, GroupClassifier::Neighbor(t)) => {
                    let want: Vec<Vec<f64>> = m
                        .train_tasks
                        .iter()
                        .map(|t| m.distribution.normalize(t))
                        .collect();
                    assert_eq!(t, &want);
                    assert!(m.grouping.is_none() && old["classifier"].is_null());
                }
                (_, c) => panic!("{method:?} read with classifier {c:?}"),
            }
            let v2 = m.to_bytes("v2.json").unwrap();
            assert!(v2.starts_with(b"{\"format\":\"maple-meta-policy\",\"version\":2,"));
            assert_eq!(MetaPolicy::from_bytes(&v2, "v2.json").unwrap(), m);
            assert_eq!(m.to_bytes("again").unwrap(), v2, "the same bytes each time");
        }
        // Version 1 with groups for a method without them is refused, named.
        let text = std::str::from_utf8(single).unwrap();
        let (_, payload) = text.split_once('\n').unwrap();
        let edited = payload.replacen("\"k\":1,", "\"k\":3,", 1);
        assert_ne!(edited, payload);
        let header = format!(
            "{{\"format\":\"{FORMAT}\",\"version\":1,\"payload_bytes\":{},\"checksum\":\"{}\"}}\n",
            edited.len(),
            checksum(edited.as_bytes())
        );
        let e = MetaPolicy::from_bytes(format!("{header}{edited}").as_bytes(), "v1.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("inconsistent") && e.contains("K = 3"), "{e}");
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        /// The payload of the sample as JSON, with one value somewhere in it
        /// replaced by `new` (`pick` chooses which, over a walk of the tree).
        fn mutate(v: &mut serde_json::Value, pick: &mut usize, new: &serde_json::Value) -> bool {
            if *pick == 0 {
                *v = new.clone();
                return true;
            }
            *pick -= 1;
            match v {
                serde_json::Value::Object(o) => o.values_mut().any(|c| mutate(c, pick, new)),
                serde_json::Value::Array(a) => a.iter_mut().any(|c| mutate(c, pick, new)),
                _ => false,
            }
        }

        fn json_value() -> impl Strategy<Value = serde_json::Value> {
            prop_oneof![
                Just(serde_json::Value::Null),
                any::<bool>().prop_map(Into::into),
                any::<u64>().prop_map(Into::into),
                any::<i64>().prop_map(Into::into),
                (-1e9f64..1e9).prop_map(Into::into),
                "[a-z_-]{0,8}".prop_map(Into::into),
                prop::collection::vec(0u64..5, 0..4).prop_map(Into::into),
                Just(serde_json::json!({})),
            ]
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(256))]

            /// Any bytes: an error, never a panic.
            #[test]
            fn arbitrary_bytes_are_refused_without_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
                prop_assert!(MetaPolicy::from_bytes(&bytes, "f").is_err());
            }

            /// The real file damaged in place (a byte changed, a tail cut):
            /// refused with the file's name, never a panic.
            #[test]
            fn damaged_files_are_refused_by_name(at in any::<prop::sample::Index>(), byte in any::<u8>(), cut in any::<bool>()) {
                let mut bytes = sample().to_bytes("meta.json").unwrap();
                let i = at.index(bytes.len());
                if cut { bytes.truncate(i) } else if bytes[i] != byte { bytes[i] = byte } else { return Ok(()) }
                let e = MetaPolicy::from_bytes(&bytes, "meta.json").unwrap_err().to_string();
                prop_assert!(e.contains("meta.json"), "{}", e);
            }

            /// Any one value of the payload replaced and the file re-checksummed:
            /// loaded only if every invariant holds, else refused; never a panic.
            #[test]
            fn rechecksummed_edits_load_only_when_consistent(pick in 0usize..200, new in json_value()) {
                let mut v = serde_json::to_value(sample()).unwrap();
                let mut p = pick;
                prop_assume!(mutate(&mut v, &mut p, &new));
                let bytes = frame(&serde_json::to_vec(&v).unwrap());
                match MetaPolicy::from_bytes(&bytes, "f") {
                    Ok(m) => prop_assert!(m.check().is_ok()),
                    Err(e) => {
                        let e = e.to_string();
                        prop_assert!(e.starts_with("f ") || e.starts_with("f:"), "{}", e);
                    }
                }
            }

            /// The same on a real version-1 file: converted and loaded only
            /// if every invariant holds, else refused; never a panic.
            #[test]
            fn rechecksummed_edits_of_a_version_1_file_load_only_when_consistent(pick in 0usize..400, new in json_value()) {
                let file: &[u8] =
                    include_bytes!("../../../tests/fixtures/meta_policy_v1/single/meta_policy.json");
                let nl = file.iter().position(|b| *b == b'\n').unwrap();
                let mut v: serde_json::Value = serde_json::from_slice(&file[nl + 1..]).unwrap();
                let mut p = pick;
                prop_assume!(mutate(&mut v, &mut p, &new));
                let bytes = frame_version(&serde_json::to_vec(&v).unwrap(), 1);
                match MetaPolicy::from_bytes(&bytes, "f") {
                    Ok(m) => prop_assert!(m.check().is_ok()),
                    Err(e) => {
                        let e = e.to_string();
                        prop_assert!(e.starts_with("f ") || e.starts_with("f:"), "{}", e);
                    }
                }
            }
        }
    }
}
