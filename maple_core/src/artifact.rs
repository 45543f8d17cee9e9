//! The meta-policy artifact: one versioned file with everything reuse needs.
//!
//! Layout: a first line of JSON, the header (`format`, `version`,
//! `payload_bytes`, `checksum`: FNV-1a 64 of the payload bytes), then the
//! payload (the [`MetaPolicy`] as JSON). A truncated file fails the length
//! check, a corrupt one the checksum, a file from another version the version
//! check, each with its own message naming the file.

use crate::forest::ForestModel;
use crate::policy::{ObsNormalizer, Policy};
use crate::task::TaskDistribution;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use thiserror::Error;

/// The format tag in the header.
pub const FORMAT: &str = "maple-meta-policy";
/// The version this build writes and reads.
pub const VERSION: u32 = 1;

/// A policy ready to run: network, parameters and the normaliser it was trained with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedPolicy {
    pub policy: Policy,
    pub params: Vec<f64>,
    pub normalizer: ObsNormalizer,
}

/// What a trained run produced, for reuse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetaPolicy {
    /// `maple-p`, `maple-r`, `single`, `nogrouping-p`, `nogrouping-r`, `lstm`, `none`.
    pub method: String,
    pub env_id: String,
    /// The resolved run config, as written to `config.json`.
    pub config: serde_json::Value,
    /// The distribution the training tasks came from (test tasks are drawn from it too).
    pub distribution: TaskDistribution,
    /// Training task parameters τ_i.
    pub train_tasks: Vec<Vec<f64>>,
    /// Group of each training task (empty for methods without groups).
    pub groups: Vec<usize>,
    /// Number of groups K.
    pub k: usize,
    /// Ψ: task feature → group (absent when K = 1 or without groups).
    pub classifier: Option<ForestModel>,
    /// One policy per group (MAPLE), per training task (Single), or one (LSTM, None).
    pub policies: Vec<TrainedPolicy>,
    /// MAPLE-R's prototypes, run on an unseen task to get its reward vector.
    pub prototypes: Vec<TrainedPolicy>,
    /// Episodes per prototype when computing a reward vector.
    pub eval_episodes: usize,
}

/// Why an artifact could not be written or read.
#[derive(Debug, Error)]
pub enum ArtifactError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a maple meta-policy file (bad header: {detail})")]
    NotAnArtifact { path: String, detail: String },
    #[error("{path} is a version {found} meta-policy; this maple reads version {VERSION}")]
    Version { path: String, found: u32 },
    #[error("{path} is truncated: payload has {found} of {expected} bytes")]
    Truncated {
        path: String,
        expected: u64,
        found: u64,
    },
    #[error("{path} is corrupt: checksum mismatch")]
    Corrupt { path: String },
    #[error("{path}: payload does not parse: {detail}")]
    Payload { path: String, detail: String },
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: String,
    version: u32,
    payload_bytes: u64,
    checksum: String,
}

/// FNV-1a 64, as hex: cheap, stable, enough to catch corruption (not tampering).
pub fn checksum(bytes: &[u8]) -> String {
    format!("{:016x}", crate::seed::fnv1a(bytes))
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder,
/// fsync, then rename, so a crash leaves the old file or the new, never half.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Ok(d) = std::fs::File::open(dir) {
        // Persist the rename itself; not every filesystem supports syncing a folder.
        let _ = d.sync_all();
    }
    Ok(())
}

impl MetaPolicy {
    /// Save to `path` (atomically).
    pub fn save(&self, path: &Path) -> Result<(), ArtifactError> {
        let io = |source| ArtifactError::Io {
            path: path.display().to_string(),
            source,
        };
        let payload = serde_json::to_vec(self).map_err(|e| ArtifactError::Payload {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
        let header = Header {
            format: FORMAT.into(),
            version: VERSION,
            payload_bytes: payload.len() as u64,
            checksum: checksum(&payload),
        };
        let mut bytes = serde_json::to_vec(&header).map_err(|e| ArtifactError::Payload {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
        bytes.push(b'\n');
        bytes.extend_from_slice(&payload);
        write_atomic(path, &bytes).map_err(io)
    }

    /// Load from `path`, checking format, version, length and checksum.
    pub fn load(path: &Path) -> Result<Self, ArtifactError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ArtifactError::Io {
            path: p.clone(),
            source,
        })?;
        let nl =
            bytes
                .iter()
                .position(|b| *b == b'\n')
                .ok_or_else(|| ArtifactError::NotAnArtifact {
                    path: p.clone(),
                    detail: "no header line".into(),
                })?;
        let header: Header =
            serde_json::from_slice(&bytes[..nl]).map_err(|e| ArtifactError::NotAnArtifact {
                path: p.clone(),
                detail: e.to_string(),
            })?;
        if header.format != FORMAT {
            return Err(ArtifactError::NotAnArtifact {
                path: p,
                detail: format!("format `{}`", header.format),
            });
        }
        if header.version != VERSION {
            return Err(ArtifactError::Version {
                path: p,
                found: header.version,
            });
        }
        let payload = &bytes[nl + 1..];
        if (payload.len() as u64) < header.payload_bytes {
            return Err(ArtifactError::Truncated {
                path: p,
                expected: header.payload_bytes,
                found: payload.len() as u64,
            });
        }
        if payload.len() as u64 != header.payload_bytes || checksum(payload) != header.checksum {
            return Err(ArtifactError::Corrupt { path: p });
        }
        serde_json::from_slice(payload).map_err(|e| ArtifactError::Payload {
            path: p,
            detail: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::TaskParamSpec;
    use crate::policy::PolicyArch;

    fn sample() -> MetaPolicy {
        let policy = Policy::new(PolicyArch::Linear, 2, 1, 2);
        MetaPolicy {
            method: "maple-p".into(),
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
            groups: vec![0],
            k: 1,
            classifier: None,
            policies: vec![TrainedPolicy {
                params: vec![0.1; policy.n_params()],
                normalizer: ObsNormalizer::new(2, true),
                policy,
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
            .replacen("\"version\":1", "\"version\":9", 1);
        std::fs::write(&path, s).unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("version 9"), "{e}");

        std::fs::write(&path, "hello").unwrap();
        let e = MetaPolicy::load(&path).unwrap_err().to_string();
        assert!(e.contains("not a maple meta-policy"), "{e}");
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
}
