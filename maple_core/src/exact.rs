//! Bit-exact serialisation of floats and of the RNG, so that a checkpoint
//! written as JSON text and read back resumes the run bit for bit (shared by
//! the optimizer backends' `save_state`).
//!
//! Floats are stored as their IEEE-754 bit patterns (`u64`): JSON text
//! parsing is not guaranteed to round-trip every `f64` to the last bit.

use crate::search::SearchError;
use crate::seed::Rng;
use rand::SeedableRng;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `#[serde(with = "exact::f64_bits")]` for one `f64`.
pub mod f64_bits {
    use super::*;
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u64(v.to_bits())
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        u64::deserialize(d).map(f64::from_bits)
    }
}

/// `#[serde(with = "exact::vec_bits")]` for a `Vec<f64>`.
pub mod vec_bits {
    use super::*;
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.to_bits())
            .collect::<Vec<u64>>()
            .serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<u64>::deserialize(d).map(|v| v.into_iter().map(f64::from_bits).collect())
    }
}

/// The full state of a ChaCha8 stream: key, stream id and position.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RngState {
    seed: Vec<u8>,
    stream: u64,
    /// `u128` word position as a decimal string (JSON numbers stop at 64 bits).
    word_pos: String,
}

impl RngState {
    /// Capture `rng`.
    pub fn save(rng: &Rng) -> Self {
        Self {
            seed: rng.get_seed().to_vec(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }
    /// Rebuild the stream at the saved position.
    pub fn load(&self) -> Result<Rng, SearchError> {
        let seed: [u8; 32] = self
            .seed
            .as_slice()
            .try_into()
            .map_err(|_| SearchError::State("RNG seed must be 32 bytes".into()))?;
        let pos: u128 = self
            .word_pos
            .parse()
            .map_err(|e| SearchError::State(format!("RNG word position: {e}")))?;
        let mut rng = Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(pos);
        Ok(rng)
    }
}
