//! `checkpoint.json`: what a killed run needs to continue, in a file that
//! proves it is intact and says which config it belongs to.
//!
//! Layout (as the meta-policy artifact): a first line of JSON, the header
//! (`format`, `version`, `payload_bytes`, `checksum`: FNV-1a 64 of the
//! payload), then the payload, the [`Checkpoint`] as JSON. The payload holds
//! `config_digest`, the checksum of the run folder's `config.json` bytes when
//! the run started, so a resume refuses a checkpoint whose bytes changed (a
//! changed digit would silently change the result) and a config edited
//! between kill and resume (a mixed result), each with its own message.
//! FNV catches damage and edits, not a deliberate forgery.

use super::reward_matrix::RewardMatrix;
use super::run::CompletedSearch;
use crate::artifact::{checksum, write_atomic};
use crate::problem::ProblemState;
use crate::search::IterRecord;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The format tag in the header.
pub const FORMAT: &str = "maple-checkpoint";
/// The version this build writes and reads. Version 1 was bare JSON with no
/// checksum and no config binding; it is refused with its own message.
pub const VERSION: u32 = 2;

/// The search a checkpoint interrupted. Where it stood (iteration, wall
/// time, evaluations) is the last record of its history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct InProgress {
    pub label: String,
    pub optimizer: serde_json::Value,
    pub problem: ProblemState,
    pub history: Vec<IterRecord>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub snapshots: Vec<super::snapshots::PolicySnapshot>,
}

/// Everything needed to resume: finished searches, the reward matrix, the
/// current search, and what the run folder looked like at that moment.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Checkpoint {
    #[serde(rename = "completed")]
    pub searches: BTreeMap<String, CompletedSearch>,
    pub reward_matrix: Option<RewardMatrix>,
    pub current: Option<InProgress>,
    /// Length of `log.jsonl` at the time of the checkpoint (later lines are replayed).
    pub log_bytes: u64,
    /// [`checksum`] of `config.json` as the run started (empty: not bound).
    pub config_digest: String,
    /// Seconds of wall time the run had spent when this was written (summed
    /// over the sessions of a resumed run).
    pub elapsed: f64,
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: String,
    version: u32,
    payload_bytes: u64,
    checksum: String,
}

/// Write `ckpt` to `path` atomically; an error says what failed.
pub(crate) fn save(path: &Path, ckpt: &Checkpoint) -> Result<(), String> {
    write_atomic(path, &encode(ckpt)?).map_err(|e| e.to_string())
}

/// The bytes of the file: header line, then payload.
pub(crate) fn encode(ckpt: &Checkpoint) -> Result<Vec<u8>, String> {
    let payload = serde_json::to_vec(ckpt).map_err(|e| e.to_string())?;
    Ok(frame(&payload))
}

/// `payload` behind its header line (format, version, length, checksum).
fn frame(payload: &[u8]) -> Vec<u8> {
    let header = Header {
        format: FORMAT.into(),
        version: VERSION,
        payload_bytes: payload.len() as u64,
        checksum: checksum(payload),
    };
    // A struct of strings and integers always serialises.
    let mut bytes = serde_json::to_vec(&header).unwrap_or_default();
    bytes.push(b'\n');
    bytes.extend_from_slice(payload);
    bytes
}

/// Read a checkpoint's bytes, checking format, version, length and checksum;
/// an error is a sentence about the file (the caller names it).
pub(crate) fn parse(bytes: &[u8]) -> Result<Checkpoint, String> {
    let nl = bytes.iter().position(|b| *b == b'\n');
    let head = &bytes[..nl.unwrap_or(bytes.len())];
    let header: Header = match serde_json::from_slice(head) {
        Ok(h) => h,
        Err(e) => {
            #[derive(Deserialize)]
            struct Legacy {
                version: u32,
            }
            if let Ok(Legacy { version: 1 }) = serde_json::from_slice(bytes) {
                return Err(
                    "written by an older maple (version 1: no checksum, not bound to \
                     config.json); this maple cannot trust it: start the run again in a new folder"
                        .into(),
                );
            }
            return Err(format!(
                "not a maple checkpoint (bad header: {e}); the file is damaged"
            ));
        }
    };
    if header.format != FORMAT {
        return Err(format!(
            "not a maple checkpoint (format `{}`)",
            header.format
        ));
    }
    if header.version != VERSION {
        return Err(format!(
            "version {}, this maple reads {VERSION}",
            header.version
        ));
    }
    let payload = nl.map_or(&[][..], |n| &bytes[n + 1..]);
    if payload.len() as u64 != header.payload_bytes {
        return Err(format!(
            "the payload has {} bytes, its header says {}: the file is truncated or damaged",
            payload.len(),
            header.payload_bytes
        ));
    }
    if checksum(payload) != header.checksum {
        return Err("checksum mismatch: the file changed after maple wrote it \
                    (damaged or edited); restore it or start the run again"
            .into());
    }
    let ckpt: Checkpoint =
        serde_json::from_slice(payload).map_err(|e| format!("the payload does not parse ({e})"))?;
    ckpt.check().map_err(|e| {
        format!("{e}: the checkpoint is internally inconsistent (edited and re-checksummed?)")
    })?;
    Ok(ckpt)
}

impl Checkpoint {
    /// What holds inside any checkpoint this build writes, so that nothing
    /// read from one can index past a vector later: every stored policy as
    /// the meta-policy reader checks it (parameters as many as the network
    /// needs, finite, normaliser as wide as the observation), the problem
    /// state's normaliser, statistics and best candidate of one width, and a
    /// square reward matrix. What must also match the run (the policy shape of
    /// each search, m) is checked where the search or matrix is used.
    fn check(&self) -> Result<(), String> {
        for (label, done) in &self.searches {
            crate::artifact::check_trained(&done.policy)
                .map_err(|e| format!("search {label}: {e}"))?;
            check_snapshots(label, &done.snapshots)?;
        }
        if let Some(cur) = &self.current {
            let label = &cur.label;
            check_snapshots(label, &cur.snapshots)?;
            let p = &cur.problem;
            let Some(d) = p.normalizer.consistent_dim() else {
                return Err(format!(
                    "search {label}: the normaliser's vectors differ in length"
                ));
            };
            if p.pending.mean.len() != d || p.pending.m2.len() != d {
                return Err(format!(
                    "search {label}: pending statistics do not have the normaliser's {d} coordinates"
                ));
            }
            if let Some(best) = &p.best {
                if best.normalizer.consistent_dim() != Some(d) {
                    return Err(format!(
                        "search {label}: the best candidate's normaliser does not have {d} coordinates"
                    ));
                }
                if best.params.iter().any(|v| !v.is_finite()) {
                    return Err(format!("search {label}: the best candidate is not finite"));
                }
            }
        }
        if let Some(r) = &self.reward_matrix {
            let m = r.returns.len();
            if let Some(i) = r.returns.iter().position(|row| row.len() != m) {
                return Err(format!(
                    "reward matrix row {i} has {} entries, the matrix has {m} rows",
                    r.returns[i].len()
                ));
            }
        }
        Ok(())
    }
}

fn check_snapshots(label: &str, snaps: &[super::snapshots::PolicySnapshot]) -> Result<(), String> {
    for s in snaps {
        crate::artifact::check_trained(&s.policy)
            .map_err(|e| format!("search {label}, snapshot {}: {e}", s.iteration))?;
    }
    Ok(())
}

/// The checkpoint reader as the fuzz targets (fuzz/, feature `fuzzing`) see
/// it: [`parse`] on `bytes` and, when they read, the bytes this build writes
/// for what was read (so a target can check that they read back the same).
/// The checkpoint's types stay private to the crate.
#[cfg(feature = "fuzzing")]
pub fn parse_for_fuzzing(bytes: &[u8]) -> Result<Vec<u8>, String> {
    encode(&parse(bytes)?)
}

/// `payload` behind a valid checkpoint header (feature `fuzzing`): what a
/// fuzz target feeds [`parse_for_fuzzing`] to get past the checksum and
/// exercise the payload's reader.
#[cfg(feature = "fuzzing")]
pub fn frame_for_fuzzing(payload: &[u8]) -> Vec<u8> {
    frame(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            log_bytes: 1234,
            config_digest: "00112233aabbccdd".into(),
            elapsed: 1.5,
            ..Checkpoint::default()
        }
    }

    #[test]
    fn a_checkpoint_round_trips() {
        assert_eq!(parse(&encode(&sample()).unwrap()).unwrap(), sample());
    }

    #[test]
    fn issue_10_a_changed_digit_or_a_cut_is_refused() {
        let bytes = encode(&sample()).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        let changed = text.replacen("1234", "1235", 1);
        assert_ne!(changed, text);
        let e = parse(changed.as_bytes()).unwrap_err();
        assert!(e.contains("checksum mismatch"), "{e}");
        let e = parse(&bytes[..bytes.len() - 3]).unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        let e = parse(b"{\"version\":1,\"completed\":{}}").unwrap_err();
        assert!(e.contains("older maple"), "{e}");
        let e = parse(b"\0\0\0").unwrap_err();
        assert!(e.contains("not a maple checkpoint"), "{e}");
    }
}
