//! What travels between ranks, encoded with postcard (serde; an `f64` is its
//! 8 little-endian bytes, so every float arrives bit for bit).
//!
//! Rank 0 → rank r (tag [`TAG_BATCH`]): a [`BatchMsg`]: the env to build,
//! the task set (parameters and features), the rayon thread count to use, and
//! the batch restricted to rank r's range of episodes. Rank r → rank 0 (tag
//! [`TAG_RESULT`]): a [`ResultMsg`]: the results of that range in order, or
//! the error that stopped it. Rank 0 → every rank (tag [`TAG_STOP`], empty):
//! the command is over.

use super::env_source::EnvSource;
use maple_core::runner::Task;
use maple_core::runner::{EpisodeBatch, EpisodeResult};
use serde::{Deserialize, Serialize};

pub const TAG_BATCH: i32 = 11;
pub const TAG_RESULT: i32 = 12;
pub const TAG_STOP: i32 = 13;

/// A batch range for one rank (owned form, as received).
#[derive(Debug, Deserialize)]
pub struct BatchMsg {
    /// Sequence number of the batch on rank 0 (the answer must carry it).
    pub id: u64,
    pub env: EnvSource,
    pub threads: usize,
    pub tasks: Vec<Task>,
    pub batch: EpisodeBatch,
}

/// [`BatchMsg`] as rank 0 writes it, borrowing what it can.
#[derive(Debug, Serialize)]
pub struct BatchMsgRef<'a> {
    pub id: u64,
    pub env: &'a EnvSource,
    pub threads: usize,
    pub tasks: &'a [Task],
    pub batch: &'a EpisodeBatch,
}

/// One rank's answer.
#[derive(Debug, Serialize, Deserialize)]
pub struct ResultMsg {
    pub id: u64,
    pub results: Result<Vec<EpisodeResult>, String>,
}

/// Encode for the wire (postcard cannot fail on these types but for memory).
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    postcard::to_allocvec(value).map_err(|e| format!("cannot encode a message: {e}"))
}

/// Decode from the wire, naming what was expected.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8], what: &str) -> Result<T, String> {
    postcard::from_bytes(bytes)
        .map_err(|e| format!("cannot decode {what} ({} bytes): {e}", bytes.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use maple_core::episode::{Episode, EpisodeOutcome};
    use maple_core::policy::{ObsNormalizer, Policy, PolicyArch, RunningStats};
    use maple_core::runner::{ActionMode, Candidate, EpisodeJob};

    #[test]
    fn batches_and_results_cross_the_wire_bit_for_bit() {
        let awkward = [
            0.1 + 0.2,
            -0.0,
            f64::MIN_POSITIVE / 3.0,
            1e308,
            f64::from_bits(0x7ff8_0000_0000_1234),
        ];
        let mut stats = RunningStats::new(2);
        stats.push(&[awkward[0], awkward[2]]);
        let batch = EpisodeBatch {
            candidates: vec![Candidate {
                policy: Policy::new(PolicyArch::Mlp { hidden: vec![3] }, 2, 1, 1),
                params: awkward.to_vec(),
                normalizer: 0,
            }],
            normalizers: vec![ObsNormalizer::new(2, true)],
            jobs: vec![EpisodeJob {
                candidate: 0,
                task: 0,
                seed: u64::MAX,
            }],
            actions: ActionMode::Gaussian {
                log_std: awkward.to_vec(),
            },
            record: true,
            collect_stats: true,
        };
        let env = EnvSource {
            id: "PointGoal-v0".into(),
            options: Some("{}".into()),
            spec_override: None,
            plugin: Some(crate::distributed::env_source::PluginFile {
                path: "/opt/plugins/libmaple_env_toy.so".into(),
                checksum: "0123456789abcdef".into(),
            }),
        };
        let tasks = vec![Task {
            params: awkward.to_vec(),
            feature: vec![awkward[1]],
        }];
        let bytes = encode(&BatchMsgRef {
            id: 7,
            env: &env,
            threads: 2,
            tasks: &tasks,
            batch: &batch,
        })
        .unwrap();
        let back: BatchMsg = decode(&bytes, "a batch").unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(back.id, 7);
        assert_eq!(back.env, env);
        assert_eq!(bits(&back.tasks[0].params), bits(&awkward));
        assert_eq!(bits(&back.batch.candidates[0].params), bits(&awkward));
        assert_eq!(back.batch.jobs, batch.jobs);

        let result = ResultMsg {
            id: 7,
            results: Ok(vec![EpisodeResult {
                outcome: EpisodeOutcome {
                    ret: awkward[0],
                    steps: 3,
                    terminated: true,
                    stats: Some(stats.clone()),
                },
                episode: Some(Episode {
                    task: 0,
                    inputs: awkward.to_vec(),
                    actions: awkward.to_vec(),
                    rewards: awkward.to_vec(),
                    terminated: false,
                    final_input: awkward.to_vec(),
                }),
            }]),
        };
        let back: ResultMsg = decode(&encode(&result).unwrap(), "a result").unwrap();
        let r = &back.results.unwrap()[0];
        assert_eq!(r.outcome.ret.to_bits(), awkward[0].to_bits());
        assert_eq!(r.outcome.stats.as_ref(), Some(&stats));
        let ep = r.episode.as_ref().unwrap();
        assert_eq!(bits(&ep.rewards), bits(&awkward));
        assert_eq!(bits(&ep.final_input), bits(&awkward));
    }

    #[test]
    fn a_truncated_message_is_an_error_naming_it() {
        let bytes = encode(&ResultMsg {
            id: 1,
            results: Err("x".into()),
        })
        .unwrap();
        let err = decode::<ResultMsg>(&bytes[..bytes.len() - 1], "a result").unwrap_err();
        assert!(err.contains("a result"), "{err}");
    }
}
